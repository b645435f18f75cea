"""bocurriculum.stats.compare: paired-by-seed and unpaired comparisons, their coverage at the
seed counts studies use, and their inputs."""

import math

import numpy as np
import pytest

from bocurriculum.stats import compare

SEEDS = range(4, 9)  # 5 final seeds, as the quick preset


def _coverage(draw, paired, reps=2000, true=10.0):
    rng = np.random.default_rng(7)
    hits = 0
    for _ in range(reps):
        a, b = draw(rng)
        c = compare(dict(zip(SEEDS, a)), dict(zip(SEEDS, b)), paired=paired)
        hits += c.low <= true <= c.high
    return hits / reps


def _correlated(tail):
    def draw(rng):
        seed_luck = rng.standard_t(tail, 5) * 40 if tail else rng.normal(0, 40, 5)
        noise = (rng.standard_t(tail, (2, 5)) if tail else rng.normal(0, 1, (2, 5))) * 15
        return 510.0 + seed_luck + noise[0], 500.0 + seed_luck + noise[1]
    return draw


def _independent(tail):
    def draw(rng):
        noise = (rng.standard_t(tail, (2, 5)) if tail else rng.normal(0, 1, (2, 5))) * 40
        return 510.0 + noise[0], 500.0 + noise[1] * 1.5
    return draw


@pytest.mark.parametrize("tail", [None, 3], ids=["normal", "t3"])
def test_paired_interval_covers_at_least_93_percent_at_5_seeds(tail):
    assert _coverage(_correlated(tail), paired=True) >= 0.93


@pytest.mark.parametrize("tail", [None, 3], ids=["normal", "t3"])
def test_unpaired_interval_covers_at_least_93_percent_at_5_seeds(tail):
    assert _coverage(_independent(tail), paired=False) >= 0.93


def test_pairing_removes_the_seeds_common_luck():
    rng = np.random.default_rng(1)
    luck = rng.normal(0, 100, 10)
    a = {s: 520 + luck[i] + rng.normal(0, 5) for i, s in enumerate(range(10))}
    b = {s: 500 + luck[i] + rng.normal(0, 5) for i, s in enumerate(range(10))}
    paired, unpaired = compare(a, b), compare(a, b, paired=False)
    assert paired.paired and not unpaired.paired
    assert paired.verdict == "higher" and unpaired.verdict.startswith("not resolved")
    assert paired.high - paired.low < 0.2 * (unpaired.high - unpaired.low)
    assert paired.correlation > 0.95 and paired.p_improvement == 1.0
    assert paired.difference == pytest.approx(np.mean([a[s] - b[s] for s in a]))


def test_paired_interval_is_students_t_on_the_differences():
    a = {1: 10.0, 2: 14.0, 3: 9.0, 4: 15.0}
    b = {1: 8.0, 2: 9.0, 3: 10.0, 4: 11.0, 99: 500.0}  # seed 99 has no partner
    c = compare(a, b)
    d = np.array([2.0, 5.0, -1.0, 4.0])
    half = 3.182446 * d.std(ddof=1) / 2  # t(0.975, 3)
    assert (c.n, c.difference) == (4, pytest.approx(2.5))
    assert (c.low, c.high) == (pytest.approx(2.5 - half), pytest.approx(2.5 + half))
    assert c.p_improvement == 0.75 and c.verdict.startswith("not resolved")


def test_per_episode_scores_are_averaged_into_the_run_score():
    a = {0: [1.0, 3.0], 1: [5.0, 7.0]}
    b = {0: 1.0, 1: 2.0}
    c = compare(a, b)
    assert c.difference == pytest.approx(((2 - 1) + (6 - 2)) / 2)


def test_without_shared_seeds_it_compares_unpaired_and_tiny_samples_resolve_nothing():
    c = compare({0: 10.0, 1: 12.0}, {5: 1.0, 6: 2.0})
    assert not c.paired and c.p_improvement == 1.0 and c.n == 4
    one = compare({0: 10.0}, {5: 1.0})
    assert math.isinf(one.low) and one.verdict.startswith("not resolved")


@pytest.mark.parametrize(("a", "match"), [({}, "non-empty mapping"), ({0: float("nan")}, "finite"),
                                          ([1.0], "mapping")])
def test_bad_scores_are_refused_naming_the_argument(a, match):
    with pytest.raises(ValueError, match=match):
        compare(a, {0: 1.0})
    with pytest.raises(ValueError, match="level"):
        compare({0: 1.0}, {0: 1.0}, level=95)


def test_the_detectable_difference_is_resolved_with_80_percent_power():
    from bocurriculum.stats import detectable_difference, seeds_to_detect

    rng = np.random.default_rng(0)
    for n, sd in ((5, 100.0), (10, 50.0)):
        delta = detectable_difference(sd, n)
        resolved = 0
        for _ in range(4000):
            d = delta + sd * rng.standard_normal(n)
            resolved += compare(dict(enumerate(d)), dict(enumerate(np.zeros(n)))).low > 0
        assert 0.76 <= resolved / 4000 <= 0.84, (n, resolved / 4000)
    assert seeds_to_detect(detectable_difference(50.0, 10), 50.0) == 10
    assert seeds_to_detect(detectable_difference(50.0, 10) + 1e-9, 50.0) == 10
    assert math.isinf(detectable_difference(50.0, 1))
    with pytest.raises(ValueError, match="difference must be a finite number > 0"):
        seeds_to_detect(0.0, 50.0)
    with pytest.raises(ValueError, match="needs more than 1000 seeds"):
        seeds_to_detect(0.1, 500.0)


def test_difference_sd_pools_the_paired_differences_against_the_reference():
    from bocurriculum.stats import difference_sd

    scores = {"ref": {1: 0.0, 2: 0.0, 3: 0.0}, "a": {1: 1.0, 2: 3.0, 3: 5.0},
              "b": {1: 10.0, 2: 10.0, 9: 4.0}}
    sd, dof = difference_sd(scores, "ref")
    # a: d = 1, 3, 5 (SS 8, 2 dof); b: shared seeds 1, 2, d = 10, 10 (SS 0, 1 dof)
    assert dof == 3 and sd == pytest.approx(math.sqrt(8 / 3))
    assert difference_sd({"ref": {1: 0.0}, "a": {1: 2.0}}, "ref") is None
