"""The search's test for a curriculum effect, by simulation at the quick study's design (11
points x 2 shared seeds, seed offset sd 74, run noise sd 115): its size, its power against
effects of known size, the upper bound's coverage; and the hyperparameters at a bound."""

import dataclasses

import numpy as np
import pytest
from sklearn.gaussian_process.kernels import ConstantKernel, Matern

from bocurriculum.search import CurriculumBO, warmup_points
from bocurriculum.search.diagnostics import hyperparameters_at_bound, point_effect_test
from bocurriculum.search.kernels import OnColumns, SeedOffset

K, R, SEED_SD, NOISE = 11, 2, 74.0, 115.0


def quick_design(rng, effects, drop=0):
    """One dataset: every point on the same R seeds; ``drop`` runs removed at random (an
    unbalanced design, as when runs fail)."""
    off = SEED_SD * rng.standard_normal(R)
    pts = [i for i in range(K) for _ in range(R)]
    sds = [s for _ in range(K) for s in range(R)]
    y = [500.0 + effects[i] + off[s] + NOISE * rng.standard_normal() for i, s in zip(pts, sds)]
    if drop:
        keep = np.sort(rng.choice(len(y), len(y) - drop, replace=False))
        pts, sds, y = ([v[j] for j in keep] for v in (pts, sds, y))
    return pts, sds, y


def fixed_effects(sd):
    """Point effects whose sample sd over the K points is exactly ``sd``."""
    a = np.linspace(-1.0, 1.0, K) ** 3
    a = a - a.mean()
    return sd * a / a.std(ddof=1)


def rejection_rate(effects, reps, seed, drop=0):
    rng = np.random.default_rng(seed)
    tests = [point_effect_test(*quick_design(rng, effects, drop)) for _ in range(reps)]
    return float(np.mean([t.p_value < 0.05 for t in tests])), tests


@pytest.mark.parametrize("drop", [0, 3])
def test_no_effect_is_rejected_at_most_at_its_nominal_size(drop):
    """2,000 no-effect datasets: the rejection rate is 5% (exact test; at most 7% allowed, the
    binomial sd at 2,000 is 0.5%), also when runs are missing (unbalanced)."""
    rate, tests = rejection_rate(np.zeros(K), 2000, 11 + drop, drop)
    assert tests[0].method == "F" and tests[0].df_effect == K - 1
    assert 0.03 <= rate <= 0.07, rate


def test_rejection_rises_with_the_effect_and_matches_the_exact_power():
    rates = []
    for sd in (0.0, 80.0, 160.0, 240.0):
        rate, tests = rejection_rate(fixed_effects(sd), 600, 7)
        # the noncentral F at the true noise: the power the test reports for its design
        exact = dataclasses.replace(tests[0], ms_resid=NOISE**2).power(sd)
        assert abs(rate - exact) < 4 * np.sqrt(exact * (1 - exact) / 600) + 0.01, (sd, rate, exact)
        rates.append(rate)
    assert rates == sorted(rates) and rates[-1] > 0.8 and rates[0] < 0.08


def test_the_upper_bound_covers_the_effect_and_the_detectable_sd_has_its_power():
    for sd in (40.0, 100.0):
        _, tests = rejection_rate(fixed_effects(sd), 800, 3)
        cover = np.mean([t.effect_upper() >= sd for t in tests])
        assert cover >= 0.93, (sd, cover)
    t = dataclasses.replace(tests[0], ms_resid=NOISE**2)
    d = t.detectable_sd()
    assert t.power(d) == pytest.approx(0.8, abs=1e-6) and t.power(d / 2) < 0.8
    # no effect: the bound is finite, and mostly positive (it is 0 only where the points
    # vary less than the noise alone would make them)
    _, tests = rejection_rate(np.zeros(K), 200, 4)
    bounds = np.array([t.effect_upper() for t in tests])
    assert np.all(np.isfinite(bounds) & (bounds >= 0)) and np.mean(bounds > 0) > 0.85


def test_diagnostics_report_the_exact_test_its_power_and_bound():
    rng = np.random.default_rng(0)
    bounds = [[0, 100], [101, 200], [201, 300]]
    points = warmup_points(bounds, K)
    pts, sds, y = quick_design(rng, np.zeros(K))
    X = [points[i] for i in pts]
    bo = CurriculumBO(bounds, [20.0] * 3)
    bo.tell(X, y, seed=sds)
    d = bo.diagnostics()
    direct = point_effect_test([tuple(p) for p in X], sds, y)
    assert d["test"] == "F" and d["df"] == [K - 1, (K - 1) * (R - 1)]
    assert d["p_value"] == pytest.approx(direct.p_value, rel=1e-12)
    assert d["effect_sd_upper"] == pytest.approx(direct.effect_upper(), rel=1e-12)
    assert d["power_effect_sd"] == pytest.approx(d["noise_sd"] / 4)
    assert 0.05 <= d["power"] < 0.2 and d["detectable_sd"] > d["power_effect_sd"]
    assert bo.diagnostics(effect_sd=1e4)["power"] > 0.99
    # one run per point on distinct seeds and no given noise: nothing to test with
    once = CurriculumBO(bounds, [20.0] * 3)
    once.tell(points[:4], [1.0, 2.0, 3.0, 4.0], seed=[0, 1, 2, 3])
    d = once.diagnostics()
    assert d["test"] == "none" and d["p_value"] is None and d["flat"] is None


def test_given_noise_without_replicates_is_a_chi_square_test():
    rng = np.random.default_rng(1)
    rates = [np.mean([point_effect_test(range(K), [None] * K,
                                        rng.normal(0, 10, K) + a, [100.0] * K).p_value < 0.05
                      for _ in range(1000)]) for a in (np.zeros(K), fixed_effects(20.0))]
    assert rates[0] <= 0.07 and rates[1] > 0.5
    assert point_effect_test(range(K), [None] * K, np.zeros(K), [1.0] * K).method == "chi2"


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="one entry per run"):
        point_effect_test([0, 1], [0], [1.0, 2.0])
    with pytest.raises(ValueError, match="noise_var must be one finite variance > 0"):
        point_effect_test([0, 1], [0, 0], [1.0, 2.0], [1.0, -1.0])


def test_at_bound_is_checked_element_by_element():
    """Fitted length scales (a vector hyperparameter) before the seed variance: a zip of
    hyperparameters with theta would misread both."""
    kernel = ConstantKernel(1.0, (1e-4, 1e4)) * OnColumns(
        Matern([1.0, 1.0, 1.0], length_scale_bounds=[(0.1, 10.0)] * 3, nu=2.5), 3
    ) + SeedOffset(0.5, (1e-6, 1e4))
    theta = kernel.theta.copy()
    theta[2] = np.log(10.0)  # the second length scale at its upper bound
    theta[-1] = np.log(1e-6)  # the seed variance at its lower bound
    found = hyperparameters_at_bound(kernel.clone_with_theta(theta), 0.01)
    assert found == ["length_scale[1]=upper", "variance=lower"], found
