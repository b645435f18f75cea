import pytest

from bocurriculum.config import PRESETS, load_config
from bocurriculum.errors import ConfigError
from bocurriculum.evaluation import episode_specs
from bocurriculum.evaluation.sets import SPLIT_SIZE, SPLITS
from bocurriculum.families.carracing import EVAL_SETS, H_KAPPA, H_P, SETTING_SETS
from bocurriculum.families.carracing import FAMILY as CR


def _seeds(specs):
    return [s.seed for s in specs]


@pytest.mark.slow  # reads every set's full test and validation lists (over a million specs)
def test_every_sets_test_and_validation_lists_are_disjoint_and_in_their_ranges():
    n = 20_000
    for name, eval_set in EVAL_SETS.items():
        lists = {split: episode_specs(CR.eval_set(name), n, split) for split in SPLITS}
        for split, specs in lists.items():
            seeds = _seeds(specs)
            assert len(set(seeds)) == n, (name, split)
            assert SPLITS[split] <= min(seeds) and max(seeds) < SPLITS[split] + SPLIT_SIZE
            # every episode's psi is one of the set's points, read by name: the distinct psi
            # of the list first (two attribute reads of each of its 20 000 specs took seconds)
            points = {(psi["turn_rate"], psi["obstacle_prob"])
                      for psi in map(dict, {s.psi for s in specs})}
            assert points <= set(eval_set.params)
        assert not set(_seeds(lists["test"])) & set(_seeds(lists["validation"])), name


@pytest.mark.slow  # builds the two full splits, a million episodes each
def test_the_full_splits_never_meet():
    test = _seeds(episode_specs(CR.eval_set("hard"), SPLIT_SIZE, "test"))
    val = _seeds(episode_specs(CR.eval_set("hard"), SPLIT_SIZE, "validation"))
    assert len(set(test)) == len(set(val)) == SPLIT_SIZE
    assert max(test) < min(val) or max(val) < min(test)
    with pytest.raises(ConfigError, match="fit in"):
        episode_specs(CR.eval_set("hard"), 1, "test", offset=SPLIT_SIZE)


def test_an_offset_list_is_the_same_seeds_further_on_and_a_prefix_does_not_depend_on_n():
    assert _seeds(episode_specs(CR.eval_set("hard"), 50, "validation", offset=200_000)) == list(
        range(SPLITS["validation"] + 200_000, SPLITS["validation"] + 200_050))
    for name in EVAL_SETS:
        assert episode_specs(CR.eval_set(name), 5_000)[:123] == episode_specs(CR.eval_set(name), 123)


def test_training_track_seeds_stay_below_the_evaluation_seeds():
    from bocurriculum.training.run import track_seed_base

    lowest = min(SPLITS.values())
    for n_envs in (1, 2, 4, 16, 256, 10_000):
        for seed in range(100):  # train.seed and every role's seeds are < 100 (config)
            firsts = set()
            for resumed in range(30):
                base = track_seed_base(seed, resumed, n_envs)
                assert 0 <= base and base + n_envs - 1 < lowest, (seed, resumed, n_envs, base)
                firsts.add(base)
            assert len(firsts) == 30  # a resume never replays an earlier segment's tracks
    # The first runs of different seeds never share a track seed (n_envs <= 10 000).
    assert [track_seed_base(s, 0, 1) for s in range(3)] == [0, 10_000, 20_000]


@pytest.mark.parametrize("preset", PRESETS)
def test_final_eval_episodes_never_meet_the_periodic_validation_episodes(preset):
    from bocurriculum.study.trial import FINAL_EVAL_OFFSET, validation_specs

    cfg = load_config(preset)
    for sets in SETTING_SETS.values():
        periodic = set(_seeds(episode_specs(CR.eval_set(sets.hard), cfg.train.eval_episodes, "validation")))
        final = validation_specs(CR.eval_set(sets.hard), cfg.search.final_eval_episodes, FINAL_EVAL_OFFSET)
        assert len(final) == cfg.search.final_eval_episodes
        assert not periodic & set(_seeds(final))
        # Both only ever on validation seeds: none is a test seed.
        test = range(SPLITS["test"], SPLITS["test"] + SPLIT_SIZE)
        assert not any(x in test for x in periodic | set(_seeds(final)))
    # The offset leaves room for far more periodic episodes than any preset uses.
    assert cfg.train.eval_episodes < FINAL_EVAL_OFFSET
    assert FINAL_EVAL_OFFSET + cfg.search.final_eval_episodes <= SPLIT_SIZE


def test_lists_are_fixed_and_cover_the_hard_grid():
    a = episode_specs(CR.eval_set("hard"), 500)
    assert a == episode_specs(CR.eval_set("hard"), 500)
    kappas = {s.turn_rate for s in a}
    ps = {s.obstacle_prob for s in a}
    assert kappas == set(H_KAPPA) and ps == set(H_P)


def test_buckets_pair_kappa_and_p_diagonally():
    for i in range(5):
        specs = episode_specs(CR.eval_set(f"bucket{i + 1}"), 10)
        assert {(s.turn_rate, s.obstacle_prob) for s in specs} == {(H_KAPPA[i], H_P[i])}


def test_bad_requests():
    with pytest.raises(ConfigError, match="evaluation set must be one of"):
        episode_specs(CR.eval_set("medium"), 10)
    with pytest.raises(ConfigError, match="positive integer"):
        episode_specs(CR.eval_set("hard"), 0)
    with pytest.raises(ConfigError, match="split"):
        episode_specs(CR.eval_set("hard"), 5, "train")
