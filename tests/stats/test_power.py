"""bocurriculum.stats.power: planning seeds, the exact power of the paired comparisons checked
by simulating them."""

import math

import numpy as np
import pytest

from bocurriculum.stats import compare


@pytest.mark.slow  # Monte-Carlo calibration: thousands of simulated studies
@pytest.mark.parametrize("estimand", ["mean", "median"])
def test_the_detectable_difference_is_resolved_with_80_percent_power(estimand):
    from bocurriculum.stats import detectable_difference, seeds_to_detect

    rng = np.random.default_rng(0)
    for n, sd in ((3, 100.0), (5, 100.0), (10, 50.0)):
        delta = detectable_difference(sd, n, estimand=estimand)
        if estimand == "median" and n < 5:
            assert math.isinf(delta)  # no distribution-free verdict from 3 seeds
            continue
        resolved = 0
        for _ in range(3000):
            d = delta + sd * rng.standard_normal(n)
            resolved += compare(dict(enumerate(d)), dict(enumerate(np.zeros(n))),
                                estimand=estimand).verdict == "higher"
        # exact (noncentral t; the sign test's binomial): within Monte-Carlo error
        assert abs(resolved / 3000 - 0.8) < 0.03, (n, resolved / 3000)
    assert seeds_to_detect(detectable_difference(50.0, 10, estimand="mean"), 50.0,
                           estimand="mean") == 10
    assert seeds_to_detect(detectable_difference(50.0, 10, estimand="mean") + 1e-9, 50.0,
                           estimand="mean") == 10
    assert math.isinf(detectable_difference(50.0, 1))
    with pytest.raises(ValueError, match="difference must be a finite number > 0"):
        seeds_to_detect(0.0, 50.0)
    with pytest.raises(ValueError, match="needs more than 1000 seeds"):
        seeds_to_detect(0.1, 500.0)


def test_the_exact_t_power_needs_more_seeds_than_the_normal_approximation_at_few_seeds():
    from scipy import stats

    from bocurriculum.stats import detectable_difference

    for n in (2, 3):
        normal = (stats.norm.ppf(0.975) + stats.norm.ppf(0.8)) / math.sqrt(n)
        approx = (stats.t.ppf(0.975, n - 1) + stats.t.ppf(0.8, n - 1)) / math.sqrt(n)
        exact = detectable_difference(1.0, n, estimand="mean")
        assert exact > approx > normal, (n, exact, approx)


def test_the_seed_range_follows_the_sds_own_uncertainty():
    from bocurriculum.stats import sd_interval, seeds_range, seeds_to_detect

    lo, hi = sd_interval(57.0, 9)
    assert lo < 57.0 < hi and sd_interval(57.0, 90)[1] < hi
    few, many = seeds_range(50.0, 57.0, 9, estimand="mean")
    point = seeds_to_detect(50.0, 57.0, estimand="mean")
    assert few < point < many
    assert seeds_range(50.0, 57.0, 1, estimand="mean")[1] is None or \
        seeds_range(50.0, 57.0, 1, estimand="mean")[1] > many


def test_difference_sd_pools_the_paired_differences_against_the_reference():
    from bocurriculum.stats import difference_sd

    scores = {"ref": {1: 0.0, 2: 0.0, 3: 0.0}, "a": {1: 1.0, 2: 3.0, 3: 5.0},
              "b": {1: 10.0, 2: 10.0, 9: 4.0}}
    sd, dof = difference_sd(scores, "ref")
    # a: d = 1, 3, 5 (SS 8, 2 dof); b: shared seeds 1, 2, d = 10, 10 (SS 0, 1 dof)
    assert dof == 3 and sd == pytest.approx(math.sqrt(8 / 3))
    assert difference_sd({"ref": {1: 0.0}, "a": {1: 2.0}}, "ref") is None
