import pytest

from bocurriculum.errors import ConfigError
from bocurriculum.evaluation import EVAL_SETS, episode_specs
from bocurriculum.evaluation.sets import H_KAPPA, H_P


def test_validation_and_test_seeds_never_overlap():
    for name in EVAL_SETS:
        test = {s.seed for s in episode_specs(name, 500, "test")}
        val = {s.seed for s in episode_specs(name, 500, "validation")}
        assert not test & val
    far = {s.seed for s in episode_specs("hard", 50, "validation", offset=200_000)}
    assert not far & {s.seed for s in episode_specs("hard", 500, "test")}


def test_lists_are_fixed_and_cover_the_hard_grid():
    a = episode_specs("hard", 500)
    assert a == episode_specs("hard", 500)
    kappas = {s.turn_rate for s in a}
    ps = {s.obstacle_prob for s in a}
    assert kappas == set(H_KAPPA) and ps == set(H_P)


def test_buckets_pair_kappa_and_p_diagonally():
    for i in range(5):
        specs = episode_specs(f"bucket{i + 1}", 10)
        assert {(s.turn_rate, s.obstacle_prob) for s in specs} == {(H_KAPPA[i], H_P[i])}


def test_bad_requests():
    with pytest.raises(ConfigError, match="evaluation set must be one of"):
        episode_specs("medium", 10)
    with pytest.raises(ConfigError, match="positive integer"):
        episode_specs("hard", 0)
    with pytest.raises(ConfigError, match="split"):
        episode_specs("hard", 5, "train")
