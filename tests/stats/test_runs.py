"""Run-level statistics over training seeds (bocurriculum.stats.runs), pinned to rliable
1.2.0."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.stats

from bocurriculum.stats import Interval, bootstrap
from bocurriculum.stats import runs as rs

N_BOOT = 300


def _matrix(run_means, n_episodes=3):
    """Returns whose row means are ``run_means`` (episode offsets -1, 0, 1, ... sum to 0)."""
    offsets = np.arange(n_episodes) - (n_episodes - 1) / 2
    return np.asarray(run_means, dtype=float)[:, None] + offsets[None, :]


# --------------------------------------------------------------------------- basics


def test_run_scores_are_row_means():
    returns = np.array([[1.0, 3.0], [0.0, -4.0], [5.0, 5.0]])
    np.testing.assert_allclose(rs.run_scores(returns), [2.0, -2.0, 5.0])


@pytest.mark.parametrize("bad, what", [
    (np.zeros(3), "2-D"),
    (np.zeros((0, 3)), "at least one"),
    (np.zeros((2, 0)), "at least one"),
    (np.array([[1.0, np.nan]]), "finite"),
    (np.array([[1.0, np.inf]]), "finite"),
])
def test_run_scores_rejects_bad_returns(bad, what):
    with pytest.raises(ValueError, match=f"returns.*{what}"):
        rs.run_scores(bad)


def test_interval_str_and_excludes_zero():
    assert str(Interval(12.345, 4.5, 20.1)) == "12.3 [4.5, 20.1]"
    assert Interval(0.734, 0.51, 0.9).formatted(2) == "0.73 [0.51, 0.90]"
    assert Interval(1.5, 1, 2).excludes_zero()
    assert Interval(-1.5, -2, -1).excludes_zero()
    assert not Interval(0, -1, 1).excludes_zero()
    assert not Interval(0, 0, 1).excludes_zero()
    with pytest.raises(ValueError, match="low <= high"):
        Interval(0, 1, -1)
    with pytest.raises(ValueError, match="Interval.point.*finite"):
        Interval(float("nan"), 0, 1)


# --------------------------------------------------------------------------- aggregate


def test_iqm_matches_hand_computed_interquartile_mean():
    runs = [7.0, 1.0, 100.0, 3.0, 5.0, 2.0, 6.0, 4.0]  # sorted: 1..7, 100
    out = rs.aggregate({"bo": _matrix(runs)}, n_boot=N_BOOT, seed=0)["bo"]
    assert out["iqm"].point == pytest.approx((3 + 4 + 5 + 6) / 4)  # the middle half
    assert out["mean"].point == pytest.approx(sum(runs) / 8)
    # the outlier moves the mean's interval more than the IQM's
    assert out["iqm"].high < out["mean"].high
    assert out["iqm"].low < 4.5 < out["iqm"].high


def test_aggregate_ci_contains_point_and_shrinks_with_more_runs():
    rng = np.random.default_rng(1)
    few = rng.normal(10.0, 2.0, size=(8, 5))
    many = rng.normal(10.0, 2.0, size=(128, 5))
    out = rs.aggregate({"few": few, "many": many}, n_boot=N_BOOT, seed=0)
    for scheme in out:
        for metric in ("mean", "iqm"):
            iv = out[scheme][metric]
            assert iv.low < iv.point < iv.high
    for metric in ("mean", "iqm"):
        width = {s: out[s][metric].high - out[s][metric].low for s in out}
        assert width["many"] < 0.5 * width["few"]


def test_aggregate_is_the_mean_and_the_trimmed_mean_of_the_run_scores():
    x = np.random.default_rng(2).normal(size=(6, 4))
    scores = x.mean(axis=1)
    out = rs.aggregate({"s": x}, n_boot=N_BOOT, seed=0)["s"]
    assert out["iqm"].point == pytest.approx(scipy.stats.trim_mean(scores, 0.25))
    # 6 runs: trim_mean cuts int(0.25 * 6) = 1 from each end
    assert out["iqm"].point == pytest.approx(np.sort(scores)[1:-1].mean())
    assert out["mean"].point == pytest.approx(x.mean())


def test_aggregate_is_seeded_and_leaves_the_global_rng_alone():
    x = {"a": np.random.default_rng(3).normal(size=(7, 4))}
    np.random.seed(11)
    first = rs.aggregate(x, n_boot=N_BOOT, seed=5)
    after = np.random.random()
    np.random.seed(11)
    expected_after = np.random.random()
    assert after == expected_after  # the global state was put back
    np.random.seed(999)  # a different global state does not change the result
    assert rs.aggregate(x, n_boot=N_BOOT, seed=5) == first
    other = rs.aggregate(x, n_boot=N_BOOT, seed=6)
    assert other["a"]["mean"].point == first["a"]["mean"].point
    assert (other["a"]["mean"].low, other["a"]["mean"].high) != \
        (first["a"]["mean"].low, first["a"]["mean"].high)


def test_aggregate_of_one_scheme_does_not_depend_on_the_others():
    rng = np.random.default_rng(4)
    a, b = rng.normal(size=(5, 3)), rng.normal(size=(9, 3))
    assert rs.aggregate({"b": b, "a": a}, N_BOOT, 0)["a"] == rs.aggregate({"a": a}, N_BOOT, 0)["a"]


def test_single_seed_collapses_to_the_point():
    x = np.array([[1.0, 2.0, 6.0]])
    out = rs.aggregate({"bo": x}, n_boot=N_BOOT, seed=0)["bo"]
    for iv in out.values():
        assert iv.low == iv.high == iv.point == pytest.approx(3.0)
    poi = rs.probability_of_improvement(x, x - 1, n_boot=N_BOOT, seed=0)
    assert poi.low == poi.high == poi.point == 1.0


@pytest.mark.parametrize("kwargs, match", [
    ({"returns_by_scheme": {}}, "returns_by_scheme"),
    ({"returns_by_scheme": {"bo": np.zeros(4)}}, r"returns_by_scheme\['bo'\].*2-D"),
    ({"returns_by_scheme": {"bo": [[1.0, np.nan]]}}, r"returns_by_scheme\['bo'\].*finite"),
    ({"returns_by_scheme": {"bo": np.zeros((2, 2))}, "n_boot": 0}, "n_boot.*>= 1.*0"),
    ({"returns_by_scheme": {"bo": np.zeros((2, 2))}, "n_boot": 2.5}, "n_boot"),
    ({"returns_by_scheme": {"bo": np.zeros((2, 2))}, "seed": -1}, "seed.*non-negative.*-1"),
])
def test_aggregate_rejects_bad_inputs(kwargs, match):
    with pytest.raises(ValueError, match=match):
        rs.aggregate(**kwargs)


# --------------------------------------------------------------------------- P(X > Y)


def test_probability_of_improvement_extremes():
    x = _matrix([10.0, 11.0, 12.0, 13.0])
    y = _matrix([0.0, 1.0, 2.0])  # fewer seeds than x
    better = rs.probability_of_improvement(x, y, n_boot=N_BOOT, seed=0)
    assert better.point == better.low == better.high == 1.0
    worse = rs.probability_of_improvement(y, x, n_boot=N_BOOT, seed=0)
    assert worse.point == worse.low == worse.high == 0.0
    same = rs.probability_of_improvement(x, x, n_boot=N_BOOT, seed=0)
    assert same.point == 0.5 and same.low < 0.5 < same.high


def test_probability_of_improvement_counts_pairs_and_ties():
    x = _matrix([1.0, 3.0, 5.0])
    y = _matrix([2.0, 3.0])
    # pairs (x > y): 3>2, 5>2, 5>3 = 3; tie 3=3 counts one half; of 6 pairs
    iv = rs.probability_of_improvement(x, y, n_boot=N_BOOT, seed=0)
    assert iv.point == pytest.approx(3.5 / 6)
    assert rs.probability_of_improvement(x, y, N_BOOT, 0) == iv
    assert rs.probability_of_improvement(x, y, N_BOOT, 1) != iv


def test_probability_of_improvement_names_bad_argument():
    with pytest.raises(ValueError, match="y must be 2-D"):
        rs.probability_of_improvement(np.zeros((2, 2)), np.zeros(2))


# --------------------------------------------------------------------------- paired


def _unpaired_interval(a, b, n_boot, seed):
    """Reference: a and b resampled fully independently (rows and columns)."""
    rng = np.random.default_rng(seed)
    diffs = np.empty(n_boot)
    for k in range(n_boot):
        ra = a[rng.integers(0, a.shape[0], a.shape[0])][:, rng.integers(0, a.shape[1], a.shape[1])]
        rb = b[rng.integers(0, b.shape[0], b.shape[0])][:, rng.integers(0, b.shape[1], b.shape[1])]
        diffs[k] = ra.mean() - rb.mean()
    return np.percentile(diffs, [2.5, 97.5])


def _loop_interval(a, b, n_boot, seed):
    """Reference: the same two-level bootstrap written as a plain loop over index draws."""
    rng = np.random.default_rng(seed)
    diffs = np.empty(n_boot)
    for k in range(n_boot):
        cols = rng.integers(0, a.shape[1], a.shape[1])
        ra = a[rng.integers(0, a.shape[0], a.shape[0])][:, cols]
        rb = b[rng.integers(0, b.shape[0], b.shape[0])][:, cols]
        diffs[k] = ra.mean() - rb.mean()
    return np.percentile(diffs, [2.5, 97.5])


def _episode_dominated(seed=0):
    """Large episode effects (sd 10), small consistent scheme effect (+1), small run noise."""
    rng = np.random.default_rng(seed)
    episode = rng.normal(0.0, 10.0, size=30)
    a = 1.0 + episode + rng.normal(0.0, 0.3, size=(6, 1)) + rng.normal(0.0, 0.5, size=(6, 30))
    b = episode + rng.normal(0.0, 0.3, size=(5, 1)) + rng.normal(0.0, 0.5, size=(5, 30))
    return a, b


def test_paired_difference_resolves_what_unpaired_resampling_cannot():
    a, b = _episode_dominated()
    paired = rs.paired_run_difference(a, b, n_boot=500, seed=0)
    assert paired.point == pytest.approx(a.mean() - b.mean())
    assert paired.low > 0 and paired.excludes_zero()
    lo, hi = _unpaired_interval(a, b, n_boot=500, seed=0)
    assert lo < 0 < hi  # unpaired, the episode spread swamps the +1
    assert (paired.high - paired.low) < 0.25 * (hi - lo)


def test_paired_difference_matches_a_loop_and_resamples_runs():
    a, b = _episode_dominated(1)
    paired = rs.paired_run_difference(a, b, n_boot=500, seed=3)
    lo, hi = _loop_interval(a, b, n_boot=500, seed=3)
    assert (paired.high - paired.low) == pytest.approx(hi - lo, rel=0.25)
    assert paired.low == pytest.approx(lo, abs=0.25 * (hi - lo))
    # with one episode only run-to-run spread is left; the interval must still be open
    one = rs.paired_run_difference(a[:, :1], b[:, :1], n_boot=500, seed=3)
    assert one.high - one.low > 0.1


def test_paired_difference_constant_shift_is_exact():
    a = np.random.default_rng(5).normal(size=(1, 12))
    iv = rs.paired_run_difference(a + 2.0, a, n_boot=N_BOOT, seed=0)
    assert iv.point == pytest.approx(2.0)
    assert iv.low == pytest.approx(2.0) and iv.high == pytest.approx(2.0)


def test_paired_difference_is_seeded():
    a, b = _episode_dominated(2)
    assert rs.paired_run_difference(a, b, N_BOOT, 7) == rs.paired_run_difference(a, b, N_BOOT, 7)
    assert rs.paired_run_difference(a, b, N_BOOT, 7) != rs.paired_run_difference(a, b, N_BOOT, 8)


def test_paired_difference_rejects_unpaired_shapes():
    with pytest.raises(ValueError, match="same n_episodes.*4 and 3"):
        rs.paired_run_difference(np.zeros((2, 4)), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="b must be finite"):
        rs.paired_run_difference(np.zeros((2, 2)), [[0.0, np.inf]])


# --------------------------------------------------------------------------- verdicts


def test_verdict_rule_and_kind_text():
    curricula = "over training seeds: a claim about curricula"
    assert rs.verdict(Interval(1.5, 1, 2), "curricula") == f"higher ({curricula})"
    assert rs.verdict(Interval(-1.5, -2, -1), "curricula") == f"lower ({curricula})"
    assert rs.verdict(Interval(0, -1, 1), "curricula") == \
        f"not resolved (the 95% interval holds 0; {curricula})"
    network = rs.verdict(Interval(1.5, 1, 2), "network")
    assert network == ("higher (over test episodes of one network per scheme: a claim about "
                       "these networks, not about curricula)")
    with pytest.raises(ValueError, match="kind.*'seeds'"):
        rs.verdict(Interval(0, -1, 1), "seeds")


def test_verdict_probability_against_one_half():
    assert rs.verdict_probability(Interval(0.8, 0.6, 0.9)) == "higher"
    assert rs.verdict_probability(Interval(0.2, 0.1, 0.4)) == "lower"
    assert rs.verdict_probability(Interval(0.6, 0.4, 0.8)) == \
        "not resolved (the interval holds 0.5)"
    # a probability interval above 0 but holding 0.5 is not "higher"
    assert rs.verdict_probability(Interval(0.5, 0.2, 0.7)) != "higher"


# --------------------------------------------------------------------------- rows


def test_comparison_rows():
    rng = np.random.default_rng(6)
    data = {"default": rng.normal(0, 1, (4, 10)), "bo": rng.normal(3, 1, (5, 10)),
            "manual": rng.normal(2.9, 1, (3, 10))}
    rows = rs.comparison_rows(data, reference="bo", n_boot=N_BOOT, seed=0)
    assert [r["scheme"] for r in rows] == ["default", "bo", "manual"]
    assert [r["n_seeds"] for r in rows] == [4, 5, 3]
    by = {r["scheme"]: r for r in rows}
    assert by["bo"]["difference"] is None and by["bo"]["p_improvement"] is None
    assert by["default"]["difference"] == rs.paired_run_difference(data["bo"], data["default"],
                                                                   N_BOOT, 0)
    assert by["default"]["p_improvement"] == rs.probability_of_improvement(
        data["bo"], data["default"], N_BOOT, 0)
    assert by["default"]["difference"].point == pytest.approx(
        data["bo"].mean() - data["default"].mean())
    assert by["default"]["verdict"].startswith("higher (over training seeds")
    assert by["default"]["verdict_probability"] == "higher"
    assert by["manual"]["mean"] == rs.aggregate({"m": data["manual"]}, N_BOOT, 0)["m"]["mean"]
    with pytest.raises(ValueError, match="reference.*'best'"):
        rs.comparison_rows(data, reference="best", n_boot=N_BOOT)
    with pytest.raises(ValueError, match=r"returns_by_scheme\['x'\].*same n_episodes"):
        rs.comparison_rows({"bo": np.zeros((2, 3)), "x": np.zeros((2, 4))}, n_boot=N_BOOT)


# --------------------------------------------------------------------------- curves


def test_performance_profile_values():
    runs = np.array([1.0, 2.0, 3.0, 4.0])
    bands = rs.performance_profiles({"bo": _matrix(runs)}, taus=np.array([0.5, 2.5, 4.5]),
                                    n_boot=N_BOOT, seed=0)
    band = bands["bo"]
    np.testing.assert_allclose(band.point, [1.0, 0.5, 0.0])
    np.testing.assert_allclose(band.point, [np.mean(runs > t) for t in band.x])
    # strictly above: a run scoring exactly tau does not count
    at = rs.performance_profiles({"bo": _matrix(runs)}, taus=np.array([2.0]), n_boot=N_BOOT)
    assert at["bo"].point[0] == 0.5
    assert band.low[0] == band.high[0] == 1.0 and band.low[2] == band.high[2] == 0.0
    assert band.low[1] < 0.5 < band.high[1]
    default = rs.performance_profiles({"bo": _matrix(runs)}, n_boot=N_BOOT, seed=0)["bo"]
    assert default.x.size == 101 and default.point[0] == 1.0 and default.point[-1] == 0.0
    assert np.all(np.diff(default.point) <= 0)


def test_sample_efficiency_is_iqm_per_point():
    rng = np.random.default_rng(7)
    values = rng.normal(size=(8, 5))
    bands = rs.sample_efficiency({"bo": (np.arange(5) * 10, values)}, n_boot=N_BOOT, seed=0)
    expected = [scipy.stats.trim_mean(values[:, j], 0.25) for j in range(5)]
    np.testing.assert_allclose(bands["bo"].point, expected)
    assert np.all(bands["bo"].low <= bands["bo"].high)
    assert np.any(bands["bo"].low < bands["bo"].high)
    one = rs.sample_efficiency({"bo": (np.arange(5), values[:1])}, n_boot=N_BOOT, seed=0)["bo"]
    np.testing.assert_array_equal(one.low, one.point)
    np.testing.assert_array_equal(one.high, one.point)
    with pytest.raises(ValueError, match=r"curves\['bo'\] x .*5"):
        rs.sample_efficiency({"bo": (np.arange(4), values)}, n_boot=N_BOOT)


def test_interval_levels_are_95_percent_against_a_normal_reference():
    """Each interval's half-width against the normal theory's 1.96 standard errors, on large
    samples where the bootstrap matches it within a few percent (a 90% interval would be
    0.84x as wide, a 50% one 0.34x)."""
    from bocurriculum.stats import aggregate, paired_run_difference

    rng = np.random.default_rng(11)
    z = 1.959964
    scores = rng.normal(100.0, 20.0, size=(400, 1))
    mean = aggregate({"x": scores}, n_boot=20_000, seed=0)["x"]["mean"]
    assert (mean.high - mean.low) / 2 == pytest.approx(z * scores.std() / 20.0, rel=0.05)
    # Rows differ, episodes do not: resampling the episodes adds nothing, so the difference's
    # standard error is that of two independent means of the row effects.
    a = np.repeat(rng.normal(50.0, 10.0, size=(300, 1)), 4, axis=1)
    b = np.repeat(rng.normal(40.0, 10.0, size=(200, 1)), 4, axis=1)
    diff = paired_run_difference(a, b, n_boot=20_000, seed=0)
    se = np.sqrt(a[:, 0].var() / 300 + b[:, 0].var() / 200)
    assert (diff.high - diff.low) / 2 == pytest.approx(z * se, rel=0.05)


# --------------------------------------------------------------------------- pinned to rliable

# Fixed data: 7 run scores, 5 run scores of another scheme (388.9 ties one of the first),
# a 6 seeds x 5 points curve, and thresholds, one of them (397.2) equal to a run score.
PIN_RUNS = np.array([412.3, 388.9, 455.1, 301.7, 430.6, 397.2, 468.4])
PIN_OTHER = np.array([395.0, 350.8, 420.2, 372.5, 388.9])
PIN_CURVE = np.array([[12.0, 55.5, 140.2, 260.8, 330.1],
                      [-8.4, 40.1, 101.7, 240.3, 350.9],
                      [20.3, 80.6, 190.4, 300.2, 372.4],
                      [5.1, 30.2, 85.0, 150.6, 210.7],
                      [15.7, 66.3, 160.9, 280.5, 341.2],
                      [-2.2, 47.8, 120.3, 255.1, 365.0]])
PIN_TAUS = np.array([350.0, 397.2, 440.0])
PIN_REPS = 20_000

# rliable 1.2.0's point estimates and 95% percentile intervals (arch 7.2.0, NumPy 2.4.6,
# SciPy 1.17.1), printed at full precision by this snippet, run once before rliable was
# dropped (the four calls in this order, after one np.random.seed(0)):
#
#     from rliable import library as rly, metrics
#     np.random.seed(0)
#     rly.get_interval_estimates(
#         {"k": PIN_RUNS[:, None]}, reps=20000,
#         func=lambda s: np.array([metrics.aggregate_mean(s), metrics.aggregate_iqm(s)]))
#     rly.get_interval_estimates(
#         {"k": (PIN_RUNS[:, None], PIN_OTHER[:, None])}, reps=20000,
#         func=lambda x, y: np.array([metrics.probability_of_improvement(x, y)]))
#     rly.get_interval_estimates(
#         {"k": PIN_CURVE}, reps=20000,
#         func=lambda m: np.array([metrics.aggregate_iqm(m[:, j]) for j in range(5)]))
#     rly.create_performance_profile({"k": PIN_RUNS[:, None]}, PIN_TAUS, reps=20000)
#
# Each entry is (point, low, high, sd): sd is the Monte-Carlo standard deviation of each
# interval end at 20000 resamples (rounded up), measured as the spread of the new code over
# seeds 1..200 (rliable over 5 global seeds gave the same or smaller spreads). The ends are
# quantiles of discrete bootstrap distributions (few runs), so an end often has sd 0: it sits
# on an atom far from the 2.5%/97.5% boundary, and any bootstrap of these data returns it.
RLIABLE_1_2_0 = {
    "mean": (407.7428571428572, 367.4142857142857, 441.72857142857134, (0.41, 0.30)),
    "iqm": (416.82, 363.38, 446.96000000000004, (0.57, 0.43)),
    "p_improvement": (0.7285714285714285, 0.4, 1.0, (0.0027, 0.0)),
    "sample_efficiency": (
        [7.6499999999999995, 52.425, 130.775, 259.175, 346.79999999999995],
        [-3.475, 37.625, 98.8, 200.575, 275.6],
        [16.849999999999998, 69.875, 168.275, 285.425, 365.0],
        ([0.11, 0.14, 0.55, 0.36, 0.53], [0.16, 0.094, 0.0061, 0.025, 0.094])),
    "performance_profile": (
        [0.8571428571428571, 0.5714285714285714, 0.2857142857142857],
        [0.5714285714285714, 0.14285714285714285, 0.0],
        [1.0, 0.8571428571428571, 0.5714285714285714],
        ([0.0, 0.023, 0.0], [0.0, 0.0, 0.033])),
}

MC_SIGMAS = 4.0
"""Tolerance of an interval end, in Monte-Carlo sds of the *difference* of two independent
bootstraps (sqrt(2) sd): both rliable's constant and ours carry bootstrap noise. Four of them
leave a normal error a 6e-5 chance of failing; a wrong definition moves an end much further
(a 90% instead of a 95% interval moves the mean's ends by about 6, against a tolerance of
2.3). An end with sd 0 must agree to 1e-9."""


def _pinned(name, seed=0, n_boot=PIN_REPS):
    """``(point, low, high)`` of the quantity ``name`` by the functions of this module."""
    if name in ("mean", "iqm"):
        iv = rs.aggregate({"k": PIN_RUNS[:, None]}, n_boot, seed)["k"][name]
        return iv.point, iv.low, iv.high
    if name == "p_improvement":
        iv = rs.probability_of_improvement(PIN_RUNS[:, None], PIN_OTHER[:, None], n_boot, seed)
        return iv.point, iv.low, iv.high
    if name == "sample_efficiency":
        band = rs.sample_efficiency({"k": (np.arange(5.0), PIN_CURVE)}, n_boot, seed)["k"]
    else:
        band = rs.performance_profiles({"k": PIN_RUNS[:, None]}, PIN_TAUS, n_boot, seed)["k"]
    return band.point, band.low, band.high


def _assert_matches_rliable(name, got):
    point, low, high, (sd_low, sd_high) = RLIABLE_1_2_0[name]
    np.testing.assert_allclose(got[0], point, rtol=1e-12, atol=1e-12,
                               err_msg=f"{name}: point estimate")
    for end, want, sd in (("low", low, sd_low), ("high", high, sd_high)):
        tol = MC_SIGMAS * math.sqrt(2.0) * np.asarray(sd) + 1e-9
        diff = np.abs(np.asarray(got[1 if end == "low" else 2]) - np.asarray(want))
        assert np.all(diff <= tol), f"{name} {end}: {got} against rliable {want}, tol {tol}"


@pytest.mark.parametrize("name", list(RLIABLE_1_2_0))
def test_matches_rliable_1_2_0_on_fixed_data(name):
    _assert_matches_rliable(name, _pinned(name))


def test_matches_rliable_when_the_resamples_come_in_many_chunks(monkeypatch):
    """The chunked draws (here ~140 resamples a chunk) give the same bootstrap."""
    monkeypatch.setattr(bootstrap, "_CHUNK_ELEMENTS", 1000)
    for name in RLIABLE_1_2_0:
        _assert_matches_rliable(name, _pinned(name, seed=3))


# --------------------------------------------------------------------------- randomness


def _all_bootstraps(seed, other=None):
    """Every bootstrapping function of the module on fixed data, as comparable numbers; with
    ``other``, a second scheme passed along with the one that is read."""
    rng = np.random.default_rng(12)
    a, b = rng.normal(0.0, 1.0, (9, 8)), rng.normal(0.1, 1.0, (7, 8))
    curve = (np.arange(4.0), rng.normal(size=(6, 4)))
    extra = {} if other is None else {"other": other}
    extra_curve = {} if other is None else {"other": (np.arange(3.0), other[:, :3])}
    taus = np.linspace(-1.5, 1.5, 41)
    agg = rs.aggregate({**extra, "a": a}, N_BOOT, seed)["a"]
    prof = rs.performance_profiles({**extra, "a": a}, taus, N_BOOT, seed)["a"]
    eff = rs.sample_efficiency({**extra_curve, "a": curve}, N_BOOT, seed)["a"]
    rows = rs.comparison_rows({"a": a, "b": b}, reference="a", n_boot=N_BOOT, seed=seed)
    return {
        "aggregate": [agg[m].low for m in agg] + [agg[m].high for m in agg],
        "probability_of_improvement": rs.probability_of_improvement(a, b, N_BOOT, seed),
        "paired_run_difference": rs.paired_run_difference(a, b, N_BOOT, seed),
        "performance_profiles": np.concatenate([prof.low, prof.high]).tolist(),
        "sample_efficiency": np.concatenate([eff.low, eff.high]).tolist(),
        "comparison_rows": [rows[1]["p_improvement"], rows[1]["difference"],
                            rows[0]["iqm"]],
    }


def test_same_seed_same_numbers_other_seed_other_numbers():
    first, again, other = _all_bootstraps(4), _all_bootstraps(4), _all_bootstraps(5)
    for name in first:
        assert again[name] == first[name], name
        assert other[name] != first[name], name


def test_results_of_a_scheme_do_not_depend_on_the_other_schemes():
    alone = _all_bootstraps(4)
    rng = np.random.default_rng(13)
    for other in (rng.normal(size=(3, 8)), rng.normal(size=(40, 8))):
        assert _all_bootstraps(4, other=other) == alone


_GLOBAL_RNG = ("seed", "get_state", "set_state", "choice", "randint", "random",
               "random_sample", "rand", "randn", "normal", "permutation", "shuffle")


def test_numpy_global_rng_is_neither_used_nor_touched(monkeypatch):
    rng = np.random.default_rng(14)
    data = {"bo": rng.normal(size=(5, 6)), "default": rng.normal(size=(4, 6))}
    curves = {"bo": (np.arange(5.0), rng.normal(size=(4, 5)))}
    np.random.seed(21)
    state = np.random.get_state()

    def refuse(*args, **kwargs):
        raise AssertionError("NumPy's global generator was called")

    for name in _GLOBAL_RNG:
        monkeypatch.setattr(np.random, name, refuse)
    calls = [
        lambda: rs.aggregate(data, N_BOOT, 1),
        lambda: rs.probability_of_improvement(data["bo"], data["default"], N_BOOT, 1),
        lambda: rs.paired_run_difference(data["bo"], data["default"], N_BOOT, 1),
        lambda: rs.comparison_rows(data, "bo", N_BOOT, 1),
        lambda: rs.performance_profiles(data, n_boot=N_BOOT, seed=1),
        lambda: rs.sample_efficiency(curves, N_BOOT, 1),
    ]
    for call in calls:
        call()
    monkeypatch.undo()
    after = np.random.get_state()
    assert after[0] == state[0] and after[2:] == state[2:]
    np.testing.assert_array_equal(after[1], state[1])
