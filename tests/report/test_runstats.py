"""Run-level statistics over training seeds (report.runstats, on rliable)."""

from __future__ import annotations

import matplotlib.image as mpimg
import numpy as np
import pytest
from rliable import library as rly
from rliable import metrics

from bocurriculum.report import runstats as rs
from bocurriculum.report.runstats import Interval

N_BOOT = 300


def _matrix(run_means, n_episodes=3):
    """Returns whose row means are ``run_means`` (episode offsets -1, 0, 1, ... sum to 0)."""
    offsets = np.arange(n_episodes) - (n_episodes - 1) / 2
    return np.asarray(run_means, dtype=float)[:, None] + offsets[None, :]


def _check_png(path):
    assert path.exists() and path.stat().st_size > 1000
    image = mpimg.imread(path)
    assert image.ndim == 3 and image.shape[0] > 100 and np.ptp(image[..., :3]) > 0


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


def test_aggregate_matches_rliable_directly():
    x = np.random.default_rng(2).normal(size=(6, 4))
    scores = x.mean(axis=1)[:, None]
    point, _ = rly.get_interval_estimates(
        {"s": scores}, lambda s: np.array([metrics.aggregate_iqm(s)]), reps=10)
    out = rs.aggregate({"s": x}, n_boot=N_BOOT, seed=0)["s"]
    assert out["iqm"].point == pytest.approx(float(point["s"][0]))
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
    np.testing.assert_allclose(band.point, rly.score_distributions(runs[:, None], band.x))
    assert band.low[0] == band.high[0] == 1.0 and band.low[2] == band.high[2] == 0.0
    assert band.low[1] < 0.5 < band.high[1]
    default = rs.performance_profiles({"bo": _matrix(runs)}, n_boot=N_BOOT, seed=0)["bo"]
    assert default.x.size == 101 and default.point[0] == 1.0 and default.point[-1] == 0.0
    assert np.all(np.diff(default.point) <= 0)


def test_sample_efficiency_is_iqm_per_point():
    rng = np.random.default_rng(7)
    values = rng.normal(size=(8, 5))
    bands = rs.sample_efficiency({"bo": (np.arange(5) * 10, values)}, n_boot=N_BOOT, seed=0)
    expected = [metrics.aggregate_iqm(values[:, j]) for j in range(5)]
    np.testing.assert_allclose(bands["bo"].point, expected)
    assert np.all(bands["bo"].low <= bands["bo"].high)
    assert np.any(bands["bo"].low < bands["bo"].high)
    one = rs.sample_efficiency({"bo": (np.arange(5), values[:1])}, n_boot=N_BOOT, seed=0)["bo"]
    np.testing.assert_array_equal(one.low, one.point)
    np.testing.assert_array_equal(one.high, one.point)
    with pytest.raises(ValueError, match=r"curves\['bo'\] x .*5"):
        rs.sample_efficiency({"bo": (np.arange(4), values)}, n_boot=N_BOOT)


# --------------------------------------------------------------------------- figures


def test_plot_performance_profile_writes_png(tmp_path):
    rng = np.random.default_rng(8)
    data = {"default": rng.normal(0, 1, (5, 6)), "bo": rng.normal(1, 1, (4, 6)),
            "single": rng.normal(0.5, 1, (1, 6))}
    out = rs.plot_performance_profile(data, tmp_path / "sub" / "profile.png", n_boot=200,
                                      seed=0, labels={"bo": "BO curriculum"})
    assert out == tmp_path / "sub" / "profile.png"
    _check_png(out)
    with pytest.raises(ValueError, match="labels.*distinct"):
        rs.plot_performance_profile(data, tmp_path / "x.png", n_boot=10,
                                    labels={"bo": "default"})


def test_plot_sample_efficiency_writes_png(tmp_path):
    rng = np.random.default_rng(9)
    curves = {"bo": (np.arange(6) * 100.0, rng.normal(size=(4, 6)).cumsum(axis=1)),
              "manual": (np.arange(9) * 70.0, rng.normal(size=(3, 9)).cumsum(axis=1)),
              "default": (np.arange(4) * 150.0, rng.normal(size=(1, 4)))}  # one seed
    out = rs.plot_sample_efficiency(curves, tmp_path / "eff.png", n_boot=200, seed=0,
                                    labels={"bo": "BO"})
    _check_png(out)


def test_interval_levels_are_95_percent_against_a_normal_reference():
    """Each interval's half-width against the normal theory's 1.96 standard errors, on large
    samples where the bootstrap matches it within a few percent (a 90% interval would be
    0.84x as wide, a 50% one 0.34x)."""
    from bocurriculum.report.runstats import aggregate, paired_run_difference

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
