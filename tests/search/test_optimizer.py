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


# Observations around a bump centred near (13, 56, 96) of SMALL_BOUNDS; far corners unexplored.
CLUSTER = [[12, 55, 97], [8, 52, 94], [16, 58, 100], [12, 50, 101], [15, 54, 93], [9, 59, 98]]


def small_grid():
    return np.array(list(itertools.product(*(range(lo, hi + 1) for lo, hi in SMALL_BOUNDS))))


def clustered(ucb_lambda):
    bo = CurriculumBO(SMALL_BOUNDS, [8.0, 8.0, 8.0], ucb_lambda=ucb_lambda)
    bo.tell(CLUSTER, [bump(x, centre=(13, 56, 96), width=(8, 8, 8)) for x in CLUSTER],
            noise_var=1.0)
    return bo


def chebyshev_to_data(p, X):
    return min(int(np.max(np.abs(np.asarray(p) - x))) for x in X)


def test_lambda_0_exploits_the_posterior_mean_and_a_large_lambda_explores():
    grid = small_grid()
    observed = {tuple(x) for x in CLUSTER}
    unused = grid[[tuple(p) not in observed for p in grid.tolist()]]

    exploit = clustered(0.0)
    mean, _ = exploit.posterior(unused)
    (p0,) = exploit.ask()
    best_mean = unused[int(np.argmax(mean))]
    # the unused point of highest posterior mean (up to a neighbour of equal merit) ...
    assert np.max(np.abs(np.asarray(p0) - best_mean)) <= 1
    assert exploit.posterior(p0)[0][0] >= mean.max() - 1e-3 * np.ptp(mean)
    # ... which is next to the data's peak, nowhere near the unexplored corners
    assert chebyshev_to_data(p0, CLUSTER) <= 2

    explore = clustered(50.0)
    _, std = explore.posterior(unused)
    (p1,) = explore.ask()
    assert explore.posterior(p1)[1][0] >= 0.95 * std.max()  # where the model knows least
    assert chebyshev_to_data(p1, CLUSTER) >= 10
    # the same GP (lambda only enters ask), so the explorer's pick has a lower mean
    np.testing.assert_allclose(explore.posterior(unused)[0], mean)
    assert explore.posterior(p1)[0][0] < exploit.posterior(p0)[0][0] - 5.0


def told_with(source, seed, ucb_lambda=1.9):
    """A GP on the realistic 'both' box whose noise comes from ``source``."""
    box = np.array(BOTH_BOUNDS)
    rng = np.random.default_rng(seed)
    X = warmup_points(BOTH_BOUNDS, 5) + [rng.integers(box[:, 0], box[:, 1] + 1).tolist()
                                         for _ in range(5)]
    if source == "replicates":
        X = X + X[:4]
    y = [bump(x) + 10.0 * rng.standard_normal() for x in X]
    bo = CurriculumBO(BOTH_BOUNDS, BOTH_LENGTH_SCALES, ucb_lambda=ucb_lambda, seed=seed)
    bo.tell(X, y, noise_var=100.0 if source == "given" else None)
    assert bo.noise_source == source
    return bo


@pytest.mark.parametrize("source", ["given", "replicates", "fitted"])
@pytest.mark.parametrize("seed", [0, 1])
def test_asked_point_beats_a_dense_random_sample_on_the_public_ucb(source, seed):
    # What ask maximises internally must be the UCB reported by ucb(), whatever the noise
    bo = told_with(source, seed)
    box = np.array(BOTH_BOUNDS)
    sample = np.random.default_rng(100 + seed).integers(box[:, 0], box[:, 1] + 1,
                                                        size=(20_000, 3))
    ucb = bo.ucb(sample)
    (p,) = bo.ask()
    tol = 1e-3 * np.ptp(ucb)
    assert np.mean(ucb > bo.ucb(p)[0] + tol) <= 1e-3
    assert bo.ucb(p)[0] >= ucb.max() - 0.02 * np.ptp(ucb)


def test_std_is_of_the_latent_function_not_of_an_observation():
    bounds = [[0, 20], [21, 40]]
    centre = [10, 30]
    rng = np.random.default_rng(0)

    # 9 replicates of noise sd 20: the mean at that point is known to about 20 / 3
    bo = CurriculumBO(bounds, [6.0, 6.0])
    bo.tell([centre] * 9 + [[0, 40], [20, 21]],
            [100.0 + 20.0 * v for v in rng.standard_normal(9)] + [0.0, 0.0])
    assert bo.noise_source == "replicates"
    sd = float(np.sqrt(bo.noise_var[0]))
    std_at, std_far = bo.posterior([centre, [0, 21]])[1]
    assert 0.5 * sd / 3 <= std_at <= 1.01 * sd / 3
    assert std_far > 3 * sd  # away from the data: the prior's spread, not the noise's

    # given noise: one observation of noise sd 20 leaves std <= 20, four halve it
    for n in (1, 4):
        bo = CurriculumBO(bounds, [6.0, 6.0])
        bo.tell([centre] * n + [[0, 40]], [100.0] * n + [0.0], noise_var=400.0)
        std_at = bo.posterior(centre)[1][0]
        assert 0.6 * 20 / np.sqrt(n) <= std_at <= 1.01 * 20 / np.sqrt(n)

    # fitted White noise on a dense noisy design: many neighbours pin the function down
    # far better than one observation, so std at a data point is well below the noise sd
    X = [[a, b] for a in range(0, 21, 2) for b in range(21, 41, 2)]
    bo = CurriculumBO(bounds, [6.0, 6.0])
    bo.tell(X, [bump(x, centre=centre, width=(6, 6)) + 20.0 * rng.standard_normal()
                for x in X])
    assert bo.noise_source == "fitted"
    assert np.all(bo.posterior(X[40:50])[1] < 0.6 * np.sqrt(bo.noise_var[0]))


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
    bo = CurriculumBO(BOTH_BOUNDS, BOTH_LENGTH_SCALES, ucb_lambda=0.0, seed=4,
                      prior_mean="zero")
    assert CurriculumBO.from_config(bo.config).config == bo.config
    assert bo.config.ucb_lambda == 0.0 and bo.config.prior_mean == "zero"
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
        ({"prior_mean": "median"}, "prior_mean must be one of"),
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
    with pytest.raises(ValueError, match="noise_var must be None or a finite number >= 0"):
        bo.tell([200, 400, 800], 1.0, noise_var=-1.0)
    with pytest.raises(ValueError, match=r"noise_var\[1\] must be None or a finite number"):
        bo.tell([[200, 400, 800], [201, 400, 800]], [1.0, 2.0], noise_var=[1.0, float("nan")])
    with pytest.raises(ValueError, match="noise_var must have one value per point"):
        bo.tell([[200, 400, 800], [201, 400, 800]], [1.0, 2.0], noise_var=[1.0])
    with pytest.raises(RuntimeError, match="nothing to rank"):
        bo.recommend()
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
    assert list(g.fixed) == bo.recommend()
    with pytest.raises(ValueError, match="dims must be two distinct"):
        posterior_grid(bo, dims=(1, 1))
    with pytest.raises(ValueError, match="n .* must be an integer >= 2"):
        posterior_grid(bo, n=1)


# ---------------------------------------------------------------- noise, prior, recommend

BOX2 = [[0, 20], [21, 40]]
CENTRE2 = (12, 30)


def bump2(p):
    return bump(p, centre=CENTRE2, width=(6, 6))


def test_noise_var_is_given_per_observation_or_pooled_from_replicates():
    X = [[2, 25], [10, 30], [18, 38]]
    bo = CurriculumBO(BOX2, [6.0, 6.0])
    bo.tell(X, [1.0, 2.0, 3.0], noise_var=[4.0, 9.0, 0.0])
    assert bo.noise_source == "given"
    np.testing.assert_allclose(bo.noise_var, [4.0, 9.0, 0.0], atol=1e-6)
    bo.tell([5, 25], 4.0, noise_var=1.0)  # a later tell keeps the earlier noises
    np.testing.assert_allclose(bo.noise_var, [4.0, 9.0, 0.0, 1.0], atol=1e-6)

    rep = CurriculumBO(BOX2, [6.0, 6.0])
    rep.tell([[2, 25], [2, 25], [10, 30], [10, 30], [18, 38]], [1.0, 3.0, 10.0, 14.0, 0.0])
    # pooled within-point variance: ((1 + 1) + (4 + 4)) / 2 degrees of freedom
    assert rep.noise_source == "replicates"
    np.testing.assert_allclose(rep.noise_var, 5.0, rtol=1e-6)
    assert rep.ranked()[0][0] == [10, 30] and len(rep.ranked()) == 3  # distinct points

    fit = CurriculumBO(BOX2, [6.0, 6.0])
    fit.tell(X, [1.0, 2.0, 3.0])
    assert fit.noise_source == "fitted" and np.all(fit.noise_var > 0)
    assert CurriculumBO(BOX2, [6.0, 6.0]).noise_source is None


def test_replicate_noise_is_within_a_factor_2_of_the_truth():
    sd = 20.0
    rng = np.random.default_rng(7)
    design = [[a, b] for a in (2, 8, 14, 19) for b in (24, 36)]  # 8 points, 3 replicates
    X = [p for p in design for _ in range(3)]
    bo = CurriculumBO(BOX2, [6.0, 6.0])
    bo.tell(X, [bump2(p) + sd * rng.standard_normal() for p in X])
    assert bo.noise_source == "replicates" and bo.noise_var.shape == (24,)
    est = np.sqrt(bo.noise_var)
    assert np.all((sd / 2 <= est) & (est <= 2 * sd)), est[0]


@pytest.mark.parametrize("noise", ["replicates", "given"])
def test_recommend_beats_the_best_observed_point_on_a_noisy_objective(noise):
    """Over 16 noisy repetitions of a fixed design, the point of highest posterior mean is
    truly better than the point of highest observed mean, on average and in most cases."""
    sd = 20.0
    design = [[a, b] for a in range(6, 19, 3) for b in range(24, 37, 3)]  # 25 points
    reps = 2 if noise == "replicates" else 1
    rec_true, max_true = [], []
    for rep in range(16):
        rng = np.random.default_rng(rep)
        X = [p for p in design for _ in range(reps)]
        y = [bump2(p) + sd * rng.standard_normal() for p in X]
        bo = CurriculumBO(BOX2, [6.0, 6.0], gp_restarts=0)
        bo.tell(X, y, noise_var=sd**2 if noise == "given" else None)
        assert bo.noise_source == noise
        means = {}
        for p, v in zip(X, y):
            means.setdefault(tuple(p), []).append(v)
        best_observed = max(means, key=lambda k: np.mean(means[k]))
        rec_true.append(bump2(bo.recommend()))
        max_true.append(bump2(best_observed))
    rec_true, max_true = np.array(rec_true), np.array(max_true)
    assert rec_true.mean() > max_true.mean() + 3.0
    assert np.sum(rec_true >= max_true - 1e-9) > len(rec_true) / 2
    assert np.sum(rec_true > max_true + 1e-9) > 2 * np.sum(rec_true < max_true - 1e-9)


def test_recommend_and_ranked_order_told_points_by_posterior_mean():
    bo = CurriculumBO(BOX2, [6.0, 6.0])
    X = [[2, 25], [12, 30], [11, 31], [18, 38]]
    bo.tell(X, [bump2(p) for p in X], noise_var=1.0)
    ranked = bo.ranked()
    means = [m for _, m in ranked]
    assert ranked[0][0] == [12, 30] == bo.recommend()
    assert sorted(map(tuple, (p for p, _ in ranked))) == sorted(map(tuple, X))
    assert means == sorted(means, reverse=True)
    np.testing.assert_allclose(means, bo.posterior([p for p, _ in ranked])[0])
    assert bo.ranked(2) == ranked[:2]
    with pytest.raises(ValueError, match="k must be None or an integer >= 1"):
        bo.ranked(0)


@pytest.mark.parametrize("prior_mean", ["zero", "mean"])
def test_far_from_the_data_the_posterior_reverts_to_the_prior_mean(prior_mean):
    X = [[0, 21], [2, 22], [1, 24], [3, 23]]  # one corner only
    y = [500.0, 520.0, 480.0, 540.0]
    bo = CurriculumBO(BOX2, [3.0, 3.0], prior_mean=prior_mean)
    bo.tell(X, y, noise_var=1.0)
    far = bo.posterior([[20, 40], [18, 39]])[0]  # several length scales away
    target = 0.0 if prior_mean == "zero" else float(np.mean(y))
    np.testing.assert_allclose(far, target, atol=0.02 * np.mean(y))
    near = bo.posterior(X)[0]
    np.testing.assert_allclose(near, y, atol=5.0)  # both fit the data themselves
