"""bocurriculum.stats.paired: paired-by-seed and unpaired comparisons, their coverage at the
seed counts studies use, their inputs, Holm's adjustment and families of comparisons."""

import math

import numpy as np
import pytest

from bocurriculum.stats import compare

SEEDS = range(4, 9)  # 5 final seeds, as the quick preset


def _coverage(draw, paired, reps=2000, true=10.0, estimand="mean"):
    rng = np.random.default_rng(7)
    hits = 0
    for _ in range(reps):
        a, b = draw(rng)
        c = compare(dict(zip(SEEDS, a)), dict(zip(SEEDS, b)), paired=paired, estimand=estimand)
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
def test_paired_mean_interval_covers_at_least_93_percent_at_5_seeds(tail):
    assert _coverage(_correlated(tail), paired=True) >= 0.93


@pytest.mark.parametrize("tail", [None, 3], ids=["normal", "t3"])
def test_unpaired_interval_covers_at_least_93_percent_at_5_seeds(tail):
    assert _coverage(_independent(tail), paired=False) >= 0.93


def _collapse(rng, n):
    """Normal differences where each seed collapses by 5 sd with probability 10% (like the
    reversed curriculum's seed 11 at 421 among scores near 700-750)."""
    d = rng.standard_normal(n)
    return d - 5.0 * (rng.random(n) < 0.1)


DIFFERENCES = {  # per-seed differences, in units of their scale
    "normal": lambda rng, n: rng.standard_normal(n),
    "t3": lambda rng, n: rng.standard_t(3, n),
    "lognormal": lambda rng, n: rng.lognormal(0.0, 1.0, n),
    "collapse": _collapse,
}


def _true_median(name):
    if name == "lognormal":
        return 1.0  # exp(0)
    if name == "collapse":  # solve 0.9 Phi(m) + 0.1 Phi(m + 5) = 0.5
        from scipy import optimize, stats
        return optimize.brentq(lambda m: 0.9 * stats.norm.cdf(m) + 0.1 * stats.norm.cdf(m + 5)
                               - 0.5, -2, 2)
    return 0.0


def _paired_coverage(name, n, estimand, reps=2000):
    rng = np.random.default_rng(20 + n)
    true = _true_median(name) if estimand == "median" else {
        "lognormal": float(np.exp(0.5)), "collapse": -0.5}.get(name, 0.0)
    hits = 0
    for _ in range(reps):
        d = 40.0 * DIFFERENCES[name](rng, n)
        luck = rng.normal(0, 60, n)  # the seed's common luck, cancelled by the pairing
        c = compare(dict(enumerate(500 + luck + d)), dict(enumerate(500 + luck)),
                    estimand=estimand)
        hits += c.low <= 40.0 * true + 1e-9 and 40.0 * true - 1e-9 <= c.high
    return hits / reps


@pytest.mark.parametrize("n", [5, 10])
@pytest.mark.parametrize("name", list(DIFFERENCES))
def test_the_median_interval_covers_at_least_93_percent_for_every_shape(name, n):
    """The verdicts' interval: 2,000 repetitions per case, at 5 and at 10 paired seeds."""
    cover = _paired_coverage(name, n, "median")
    assert cover >= 0.93, (name, n, cover)


def test_the_mean_interval_under_covers_for_skewed_differences():
    """Why the median is the default: Student's t misses the mean of lognormal differences."""
    assert _paired_coverage("lognormal", 5, "mean", reps=1000) < 0.88


def test_the_median_interval_is_the_sign_tests_order_statistics():
    d = [3.0, -1.0, 4.0, 1.0, 5.0, 9.0, 2.0, 6.0, 5.0, 3.0]
    c = compare(dict(enumerate(d)), dict.fromkeys(range(10), 0.0))
    assert c.estimand == "median" and c.difference == 3.5
    assert (c.low, c.high) == (1.0, 6.0)  # the 2nd and 9th of 10: coverage 1 - 2 * 11/1024
    assert c.coverage == pytest.approx(1 - 22 / 1024)
    assert c.p_value == pytest.approx(2 * 11 / 1024) and c.verdict == "higher"
    assert c.mean_difference == pytest.approx(np.mean(d))
    # paired by seed, not by position: seed 9's partner is seed 9 whatever the dict order
    shuffled = dict(reversed(list(dict(enumerate(d)).items())))
    assert compare(shuffled, dict.fromkeys(range(10), 0.0)).formatted() == c.formatted()
    b = {s: float(s) for s in range(10)}
    paired = compare({s: b[s] + d[s] for s in reversed(range(10))}, b)
    assert paired.formatted() == c.formatted()
    # five seeds: [min, max] at 93.75%, and a verdict only when every seed agrees
    five = compare(dict(enumerate(d[:5])), dict.fromkeys(range(5), 0.0))
    assert five.coverage == pytest.approx(0.9375) and five.low == -1.0
    assert five.verdict.startswith("not resolved (the 93.8% interval holds 0)")
    assert compare(dict(enumerate([1.0, 2, 3, 4, 5])), dict.fromkeys(range(5), 0.0)).verdict == "higher"
    # four seeds: no distribution-free verdict at all
    four = compare(dict(enumerate([1.0, 2, 3, 4])), dict.fromkeys(range(4), 0.0))
    assert four.low > 0 and four.verdict.startswith("not resolved (4 seeds give")
    # a zero-variance difference from 2 seeds is not "lower"
    assert compare({0: 1.0, 1: 1.0}, {0: 2.0, 1: 2.0}).verdict.startswith("not resolved")


@pytest.mark.parametrize("estimand", ["median", "mean"])
def test_a_difference_without_spread_is_judged_by_its_seed_count_not_its_zero_width(estimand):
    """Every seed's difference the same: Student's t interval would be a single point (and
    its p 0) at any seed count; the sign test's stands in, so 2 agreeing seeds say "not
    resolved", as they do for the median, and 6 say "lower" (p = 2 / 2^6)."""
    two = compare({0: 1.0, 1: 1.0}, {0: 2.0, 1: 2.0}, estimand=estimand)
    assert two.verdict.startswith("not resolved (2 seeds give"), two.verdict
    assert not two.resolved and two.p_value == pytest.approx(0.5)
    assert two.difference == -1.0 and two.estimand == estimand
    six = compare(dict.fromkeys(range(6), 1.0), dict.fromkeys(range(6), 2.0), estimand=estimand)
    assert six.verdict == "lower" and six.p_value == pytest.approx(2 / 64)
    # Holm's adjustment of such a p cannot resolve it either
    assert not two.adjusted(two.p_value).resolved
    # no difference at all: never resolved
    assert compare(dict.fromkeys(range(6), 1.0), dict.fromkeys(range(6), 1.0),
                   estimand=estimand).verdict.startswith("not resolved")


def test_two_constant_schemes_unpaired_need_enough_seeds_for_a_verdict():
    """Unpaired, both schemes constant: Welch's interval is a point; the exact permutation
    test of the separation (p = 2 / C(n_a + n_b, n_a)) decides instead."""
    small = compare({0: 1.0, 1: 1.0}, {5: 2.0, 6: 2.0})
    assert not small.paired and small.verdict.startswith("not resolved")
    assert small.p_value == pytest.approx(2 / 6)
    big = compare(dict.fromkeys(range(5), 1.0), {s: 2.0 for s in range(10, 15)})
    assert big.verdict == "lower" and big.p_value == pytest.approx(2 / 252)


def test_the_paired_probability_of_improvement_has_an_exact_interval():
    c = compare(dict(enumerate([1.0, 2, 3, -1, 0])), dict.fromkeys(range(5), 0.0))
    assert c.p_improvement == pytest.approx(3.5 / 5)  # 3 wins, 1 tie
    from scipy import stats
    assert c.p_improvement_low == pytest.approx(stats.beta.ppf(0.025, 3, 3))
    assert c.p_improvement_high == pytest.approx(stats.beta.ppf(0.975, 5, 1))
    assert c.formatted_improvement().startswith("0.70 [")
    unpaired = compare({0: 10.0, 1: 12.0}, {5: 1.0, 6: 2.0})
    assert unpaired.p_improvement_low is None and unpaired.formatted_improvement() == "1.00"


def test_holm_keeps_the_family_wise_error_and_adjusts_verdicts():
    from bocurriculum.stats import holm

    assert holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    assert holm([0.5]) == [0.5] and holm([]) == []
    with pytest.raises(ValueError, match="probabilities"):
        holm([0.1, 1.5])
    # 2,000 families of 5 true-null comparisons: at most 5% have any adjusted p < 0.05
    rng = np.random.default_rng(3)
    any_reject = np.mean([min(holm(rng.random(5))) < 0.05 for _ in range(2000)])
    assert any_reject <= 0.06
    c = compare(dict(enumerate([1.0, 2, 3, 4, 5, 6, 7, 8, 9, 10])), dict.fromkeys(range(10), 0.0))
    assert c.verdict == "higher" and c.adjusted(0.07).verdict.startswith(
        "not resolved (adjusted p = 0.07")
    assert c.adjusted(0.01).verdict == "higher"


def test_pairing_removes_the_seeds_common_luck():
    rng = np.random.default_rng(1)
    luck = rng.normal(0, 100, 10)
    a = {s: 520 + luck[i] + rng.normal(0, 5) for i, s in enumerate(range(10))}
    b = {s: 500 + luck[i] + rng.normal(0, 5) for i, s in enumerate(range(10))}
    paired, unpaired = compare(a, b, estimand="mean"), compare(a, b, paired=False)
    assert paired.paired and not unpaired.paired
    assert paired.verdict == "higher" and unpaired.verdict.startswith("not resolved")
    assert paired.high - paired.low < 0.2 * (unpaired.high - unpaired.low)
    assert paired.correlation > 0.95 and paired.p_improvement == 1.0
    assert paired.difference == pytest.approx(np.mean([a[s] - b[s] for s in a]))


def test_paired_interval_is_students_t_on_the_differences():
    a = {1: 10.0, 2: 14.0, 3: 9.0, 4: 15.0}
    b = {1: 8.0, 2: 9.0, 3: 10.0, 4: 11.0, 99: 500.0}  # seed 99 has no partner
    c = compare(a, b, estimand="mean")
    d = np.array([2.0, 5.0, -1.0, 4.0])
    half = 3.182446 * d.std(ddof=1) / 2  # t(0.975, 3)
    assert (c.n, c.difference) == (4, pytest.approx(2.5))
    assert (c.low, c.high) == (pytest.approx(2.5 - half), pytest.approx(2.5 + half))
    assert c.p_improvement == 0.75 and c.verdict.startswith("not resolved")


def test_per_episode_scores_are_averaged_into_the_run_score():
    a = {0: [1.0, 3.0], 1: [5.0, 7.0]}
    b = {0: 1.0, 1: 2.0}
    c = compare(a, b, estimand="mean")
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


def test_a_family_keeps_its_primary_alone_and_holm_adjusts_the_others():
    from bocurriculum.stats import compare_family, holm

    rng = np.random.default_rng(5)
    base = {s: 500.0 + 50 * rng.standard_normal() for s in range(10)}
    shift = {"bo": 40.0, "manual": 30.0, "default": 0.0, "hard": 10.0}
    scores = {k: {s: v + d + 10 * rng.standard_normal() for s, v in base.items()}
              for k, d in shift.items()}
    pairs = [("bo", "default"), ("bo", "manual"), ("bo", "hard"), ("x", "bo")]
    family = compare_family(scores, pairs, primary=("bo", "manual"))
    assert [(a, b, first) for a, b, _, first in family] == [
        ("bo", "manual", True), ("bo", "default", False), ("bo", "hard", False)]
    primary = family[0][2]
    assert primary.p_adjusted is None and primary == compare(scores["bo"], scores["manual"])
    raw = [compare(scores["bo"], scores[b]).p_value for b in ("default", "hard")]
    assert [c.p_adjusted for *_, c, _ in family[1:]] == pytest.approx(holm(raw))
    # without a primary every comparison is adjusted; a lone one is not
    assert all(c.p_adjusted is not None for *_, c, _ in compare_family(scores, pairs[:3]))
    assert compare_family(scores, pairs[:1])[0][2].p_adjusted is None


@pytest.mark.parametrize("n", [5, 10])
def test_the_paired_probability_of_improvement_interval_covers_its_probability(n):
    """Clopper-Pearson over shared seeds: 2,000 repetitions, normal differences with a true
    P(win) of Phi(0.5) = 0.69; exact, so at least the nominal 95% (a little more: it is
    conservative)."""
    from scipy import stats

    rng = np.random.default_rng(40 + n)
    true = float(stats.norm.cdf(0.5))
    hits = 0
    for _ in range(2000):
        d = rng.normal(0.5, 1.0, n)
        c = compare(dict(enumerate(d)), dict.fromkeys(range(n), 0.0))
        hits += c.p_improvement_low <= true <= c.p_improvement_high
    assert hits / 2000 >= 0.95, hits / 2000
