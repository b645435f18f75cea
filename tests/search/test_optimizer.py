import itertools
import json

import numpy as np
import pytest
from search_tasks import BOTH_BOUNDS, BOTH_LENGTH_SCALES, bump

from bocurriculum.search import BOConfig, CurriculumBO, is_feasible, posterior_grid, warmup_points

SMALL_BOUNDS = [[0, 30], [40, 70], [80, 110]]


def quadratic(point, centre=(230, 360, 810)):
    # 100 at the centre, about 0 at the farthest corner of the "both" box
    z = (np.asarray(point, float) - centre) / np.array([100.0, 120.0, 100.0])
    return float(100.0 * (1.0 - np.sum(z**2) / 1.5))


def run_bo(f, n_bo=14, **kwargs):
    bo = CurriculumBO(BOTH_BOUNDS, BOTH_LENGTH_SCALES, **kwargs)
    warm = warmup_points(BOTH_BOUNDS, 5)
    bo.tell(warm, [f(p) for p in warm])
    for _ in range(n_bo):
        (p,) = bo.ask()
        bo.tell(p, f(p))
    return bo, max(f(p) for p in warm)


@pytest.mark.parametrize("f", [bump, quadratic], ids=["gaussian-bump", "quadratic"])
def test_reaches_the_maximum_in_5_warmup_plus_14_bo_evaluations(f):
    bo, warm_best = run_bo(f)
    assert warm_best < 97.0  # the warm-up alone is not enough ...
    assert bo.y.max() >= 97.0  # ... 14 BO steps get within 3 % of the maximum of 100
    assert bo.n_observations == 19


def fitted_small(seed=0, n=6, **kwargs):
    rng = np.random.default_rng(seed)
    bo = CurriculumBO(SMALL_BOUNDS, [8.0, 8.0, 8.0], seed=seed, **kwargs)
    X = [sorted_point(rng) for _ in range(n)]
    bo.tell(X, [bump(x, centre=(12, 55, 97), width=(8, 8, 8)) for x in X])
    return bo


def sorted_point(rng):
    lo, hi = np.array(SMALL_BOUNDS).T
    return rng.integers(lo, hi + 1).tolist()


@pytest.mark.parametrize("ucb_lambda", [0.0, 1.9, 5.0])
def test_ask_maximises_ucb_over_the_dense_integer_grid(ucb_lambda):
    bo = fitted_small(ucb_lambda=ucb_lambda)
    grid = np.array(list(itertools.product(*(range(lo, hi + 1) for lo, hi in SMALL_BOUNDS))))
    ucb = bo.ucb(grid)
    observed = {tuple(map(int, x)) for x in bo.X}
    unused = np.array([tuple(p) not in observed for p in grid.tolist()])
    (p,) = bo.ask()
    tol = 1e-6 * (ucb.max() - ucb.min())
    assert bo.ucb(p)[0] >= ucb[unused].max() - tol


def test_ucb_is_mean_plus_lambda_std():
    bo = fitted_small(ucb_lambda=1.9)
    X = np.array([[3, 50, 90], [20, 60, 100.5]])
    mean, std = bo.posterior(X)
    np.testing.assert_allclose(bo.ucb(X), mean + 1.9 * std)
    assert mean.shape == std.shape == (2,) and np.all(std >= 0)


def test_std_is_of_the_latent_function_without_observation_noise():
    from sklearn.gaussian_process import GaussianProcessRegressor

    bo = fitted_small(n=8)
    scale = np.abs(bo.y).max()  # the default y_scale
    gp = GaussianProcessRegressor(kernel=bo.kernel, optimizer=None, alpha=1e-10)
    gp.fit(bo.X, bo.y / scale)
    X = np.vstack([bo.X, [[30, 40, 110], [0, 70, 80]]])
    mean, std = bo.posterior(X)
    ref_mean, ref_std = gp.predict(X, return_std=True)  # includes the White noise
    np.testing.assert_allclose(mean, ref_mean * scale, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(std**2, (ref_std**2 - bo.kernel.k2.noise_level) * scale**2,
                               rtol=1e-6, atol=1e-9)


def test_length_scales_stay_fixed_unless_fitting_is_asked_for():
    fixed = fitted_small(n=12)
    np.testing.assert_array_equal(fixed.length_scales, [8.0, 8.0, 8.0])
    fitted = fitted_small(n=12, fit_length_scales=True)
    assert not np.allclose(fitted.length_scales, [8.0, 8.0, 8.0])
    # output scale and noise are fitted in both cases
    assert fixed.kernel.k1.k1.constant_value != 1.0
    assert fixed.kernel.k2.noise_level != fixed.config.noise


def test_points_are_valid_and_new_even_when_ranges_overlap():
    bounds = [[0, 20], [0, 20], [0, 20]]
    bo = CurriculumBO(bounds, [4.0, 4.0, 4.0], seed=3, ucb_lambda=0.5, n_restarts=5)
    box = np.array(bounds)
    for _ in range(25):
        p = bo.ask(2 if bo.n_observations % 2 else 1)
        for q in p:
            assert is_feasible(q, box), q
            assert tuple(q) not in {tuple(map(int, x)) for x in bo.X}
        bo.tell(p, [-float(np.sum((np.array(q) - [5, 6, 7]) ** 2)) for q in p])
    assert bo.n_observations > 25


def test_batch_points_are_distinct_and_avoid_evaluated_and_pending():
    bo = fitted_small()
    pending = [[12, 55, 97], [13, 55, 97]]
    pts = bo.ask(4, pending=pending)
    used = {tuple(map(int, x)) for x in bo.X} | {tuple(p) for p in pending}
    assert len({tuple(p) for p in pts}) == 4
    assert not used & {tuple(p) for p in pts}
    assert all(is_feasible(p, np.array(SMALL_BOUNDS)) for p in pts)


def test_batch_starts_with_the_sequential_choice():
    bo = fitted_small()
    assert bo.ask(3)[0] == bo.ask(1)[0]


def test_exploiting_never_repeats_the_best_point():
    bounds = [[0, 10], [20, 30]]
    bo = CurriculumBO(bounds, [3.0, 3.0], ucb_lambda=0.0, n_restarts=5)
    X = [[5, 25], [0, 20], [10, 30], [0, 30], [10, 20]]
    bo.tell(X, [-float((a - 5) ** 2 + (b - 25) ** 2) for a, b in X])
    (p,) = bo.ask()
    assert p != [5, 25] and max(abs(p[0] - 5), abs(p[1] - 25)) == 1


def test_ask_fills_and_then_exhausts_a_tiny_space():
    bounds = [[0, 3], [1, 4]]  # 10 valid points a < b
    valid = [[a, b] for a in range(4) for b in range(1, 5) if a < b]
    bo = CurriculumBO(bounds, [1.0, 1.0], n_restarts=2, n_candidates=10)
    bo.tell(valid[:7], [float(sum(p)) for p in valid[:7]])
    assert sorted(bo.ask(3)) == sorted(valid[7:])
    bo.tell(valid[7:], [1.0, 2.0, 3.0])
    with pytest.raises(RuntimeError, match="exhausted"):
        bo.ask()


def test_ask_is_deterministic_given_seed_and_data():
    assert fitted_small(seed=1).ask(2) == fitted_small(seed=1).ask(2)


def test_before_any_observation_ask_is_random_and_valid():
    bo = CurriculumBO(BOTH_BOUNDS, BOTH_LENGTH_SCALES)
    pts = bo.ask(3)
    assert len({tuple(p) for p in pts}) == 3
    assert all(is_feasible(p, np.array(BOTH_BOUNDS)) for p in pts)
    mean, std = bo.posterior(pts)
    np.testing.assert_array_equal(mean, 0.0)  # the prior mean is 0
    assert np.all(std > 0)


def test_y_scale_is_a_change_of_units_only():
    X = warmup_points(BOTH_BOUNDS, 5) + [[200, 420, 760], [170, 350, 800]]
    y = [500.0 + bump(x) for x in X]
    probe = np.array([[190, 400, 770], [240, 340, 740], [160, 445, 825]])
    results = []
    for y_scale in (None, 300.0, 2000.0):  # of the order of |y|, so C stays in its bounds
        bo = CurriculumBO(BOTH_BOUNDS, BOTH_LENGTH_SCALES, y_scale=y_scale)
        bo.tell(X, y)
        results.append(bo.posterior(probe))
    for mean, std in results[1:]:
        np.testing.assert_allclose(mean, results[0][0], rtol=1e-3)
        np.testing.assert_allclose(std, results[0][1], rtol=1e-2)


def test_tell_single_and_batch_agree():
    X = warmup_points(BOTH_BOUNDS, 4)
    a = CurriculumBO(BOTH_BOUNDS, BOTH_LENGTH_SCALES)
    a.tell(X, [bump(x) for x in X])
    b = CurriculumBO(BOTH_BOUNDS, BOTH_LENGTH_SCALES)
    for x in X[:3]:
        b.tell(x, bump(x))
    b.tell(X[3:], [bump(X[3])])
    b.tell([], [])  # an empty batch changes nothing
    np.testing.assert_allclose(a.posterior(X)[0], b.posterior(X)[0], rtol=1e-6)


def test_config_round_trips_and_serialises():
    bo = CurriculumBO(BOTH_BOUNDS, BOTH_LENGTH_SCALES, ucb_lambda=2.0, seed=4)
    assert CurriculumBO.from_config(bo.config).config == bo.config
    d = json.loads(json.dumps(bo.config.to_dict()))
    assert d["bounds"] == BOTH_BOUNDS and d["length_scales"] == BOTH_LENGTH_SCALES
    assert BOConfig(**d) == bo.config


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"bounds": [[250, 150], [330, 450], [730, 830]]}, r"bounds\[0\] must have lower < upper"),
        ({"bounds": [1, 2, 3]}, r"shape \(d, 2\)"),
        ({"length_scales": [19.9, 26.5]}, "length_scales must be 3 finite positive"),
        ({"length_scales": [19.9, -1.0, 3.0]}, "length_scales must be 3 finite positive"),
        ({"ucb_lambda": -0.1}, "ucb_lambda must be >= 0"),
        ({"ucb_lambda": float("nan")}, "ucb_lambda must be a finite number"),
        ({"seed": -1}, "seed must be an integer >= 0; got -1"),
        ({"seed": 1.5}, "seed must be an integer"),
        ({"n_restarts": 0}, "n_restarts must be an integer >= 1"),
        ({"n_candidates": 0}, "n_candidates must be an integer >= 1"),
        ({"noise": 1.0}, "noise must be a number inside noise_bounds"),
        ({"noise_bounds": (1e-2, 1e-3)}, "noise_bounds must be two finite numbers 0 < low < high"),
        ({"y_scale": 0.0}, "y_scale must be None or a finite number > 0"),
        ({"fit_length_scales": "yes"}, "fit_length_scales must be True or False"),
    ],
)
def test_invalid_settings_are_rejected(kwargs, match):
    args = {"bounds": BOTH_BOUNDS, "length_scales": BOTH_LENGTH_SCALES, **kwargs}
    with pytest.raises(ValueError, match=match):
        CurriculumBO(**args)


def test_invalid_tell_and_ask_are_rejected():
    bo = CurriculumBO(BOTH_BOUNDS, BOTH_LENGTH_SCALES)
    with pytest.raises(ValueError, match=r"coordinate 0 is 100, outside \[150, 250\]"):
        bo.tell([100, 400, 800], 1.0)
    with pytest.raises(ValueError, match="y must be a finite number; got nan"):
        bo.tell([200, 400, 800], float("nan"))
    with pytest.raises(ValueError, match="one value per point"):
        bo.tell([[200, 400, 800], [201, 400, 800]], [1.0])
    with pytest.raises(ValueError, match="3 coordinates"):
        bo.tell([200, 400], 1.0)
    with pytest.raises(ValueError, match="n must be an integer >= 1; got 0"):
        bo.ask(0)
    with pytest.raises(ValueError, match=r"pending\[0\] must lie inside the bounds"):
        bo.ask(1, pending=[[0, 400, 800]])
    assert bo.n_observations == 0


def test_posterior_grid_matches_the_posterior():
    bo = fitted_small()
    g = posterior_grid(bo, dims=(0, 2), n=7)
    assert g.mean.shape == g.std.shape == g.feasible.shape == (7, 7)
    point = np.array(g.fixed)
    point[0], point[2] = g.axis_i[3], g.axis_j[5]
    mean, std = bo.posterior(point)
    assert g.mean[3, 5] == pytest.approx(mean[0]) and g.std[3, 5] == pytest.approx(std[0])
    assert g.feasible.all() and g.observed.shape == (6, 2) and g.observed_y.shape == (6,)
    assert list(g.fixed) == bo.X[np.argmax(bo.y)].tolist()
    with pytest.raises(ValueError, match="dims must be two distinct"):
        posterior_grid(bo, dims=(1, 1))
    with pytest.raises(ValueError, match="n .* must be an integer >= 2"):
        posterior_grid(bo, n=1)
