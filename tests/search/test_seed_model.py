"""The seed-offset model of CurriculumBO, its diagnostics (the test for signal) and the
distinct confirmation candidates."""

import numpy as np
import pytest
from search_tasks import BOTH_BOUNDS, BOTH_LENGTH_SCALES
from sklearn.gaussian_process.kernels import Matern

from bocurriculum.search import CurriculumBO, Journal, distinct_top, warmup_points
from bocurriculum.search.journal import TrialRecord
from bocurriculum.search.model import additive_residual_variance

BOUNDS = [[0, 100], [101, 200], [201, 300]]
LS = [20.0, 20.0, 20.0]


def gp_design(rng, signal_sd, seed_sd, noise_sd, n_points=15, n_seeds=6):
    """Per-seed observations of a curriculum function drawn from the model's own prior."""
    pts = np.array(warmup_points(BOUNDS, n_points), dtype=float)
    K = signal_sd**2 * Matern(LS, nu=2.5)(pts) + 1e-9 * np.eye(n_points)
    f = 500.0 + np.linalg.cholesky(K) @ rng.standard_normal(n_points)
    offsets = seed_sd * rng.standard_normal(n_seeds)
    X, y, seeds = [], [], []
    for i, p in enumerate(pts):
        for s in range(n_seeds):
            X.append(p.tolist())
            y.append(f[i] + offsets[s] + noise_sd * rng.standard_normal())
            seeds.append(s)
    return X, y, seeds, offsets


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_seed_model_recovers_signal_seed_and_noise_sds_within_2x(seed):
    rng = np.random.default_rng(seed)
    X, y, seeds, offsets = gp_design(rng, signal_sd=50.0, seed_sd=40.0, noise_sd=10.0)
    bo = CurriculumBO(BOUNDS, LS)
    bo.tell(X, y, seed=seeds)
    d = bo.diagnostics()
    assert bo.noise_source == "replicates"
    assert 25.0 <= d["signal_sd"] <= 100.0
    # the offsets' own spread is what 6 seeds can show
    true_seed_sd = float(np.std(offsets, ddof=1))
    assert true_seed_sd / 2 <= d["seed_sd"] <= 2 * true_seed_sd
    assert 5.0 <= d["noise_sd"] <= 20.0
    assert not d["flat"]
    # the seedless model counts the offsets as noise
    plain = CurriculumBO(BOUNDS, LS)
    plain.tell(X, y)
    assert plain.diagnostics()["noise_sd"] > 2 * d["noise_sd"]
    assert plain.diagnostics()["seed_sd"] == 0.0


def bump(p):
    c = np.array([40.0, 150.0, 250.0])
    return 40.0 * float(np.exp(-np.sum(((np.asarray(p) - c) / 25.0) ** 2) / 2))


def test_seed_model_recommends_better_than_the_seedless_model_under_large_offsets():
    """Each trial trains 2 of 6 seeds whose offsets (sd 60) dwarf the bump (height 40): a
    trial mean is mostly which seeds it drew, unless the model knows the seeds."""
    regret_seeded, regret_plain = [], []
    for r in range(8):
        rng = np.random.default_rng(100 + r)
        offsets = 60.0 * rng.standard_normal(6)
        points = warmup_points(BOUNDS, 20)
        X, y, seeds = [], [], []
        for p in points:
            for s in rng.choice(6, 2, replace=False):
                X.append(p)
                y.append(bump(p) + offsets[s] + 5.0 * rng.standard_normal())
                seeds.append(int(s))
        seeded, plain = CurriculumBO(BOUNDS, LS), CurriculumBO(BOUNDS, LS)
        seeded.tell(X, y, seed=seeds)
        plain.tell(X, y)
        best = max(bump(p) for p in points)
        regret_seeded.append(best - bump(seeded.recommend()))
        regret_plain.append(best - bump(plain.recommend()))
    assert np.mean(regret_seeded) < 0.5 * np.mean(regret_plain)
    assert np.mean(regret_seeded) < 3.0


def test_flat_on_a_constant_objective_and_not_on_a_clear_bowl():
    rng = np.random.default_rng(5)
    points = warmup_points(BOUNDS, 12)
    offsets = 30.0 * rng.standard_normal(3)
    X = [p for p in points for _ in range(3)]
    seeds = [s for _ in points for s in range(3)]
    constant = [400.0 + offsets[s] + 20.0 * rng.standard_normal() for s in seeds]
    centre = np.array([50.0, 150.0, 250.0])
    bowl = [400.0 - 0.05 * float(np.sum((np.asarray(p) - centre) ** 2)) + offsets[s]
            + 20.0 * rng.standard_normal() for p, s in zip(X, seeds)]
    flat = CurriculumBO(BOUNDS, LS)
    flat.tell(X, constant, seed=seeds)
    d = flat.diagnostics()
    assert d["flat"] and d["p_value"] >= 0.05
    assert d["signal_sd"] < d["noise_sd"] / 4 and d["posterior_range"] < 10.0
    # an exactly constant objective: the output scale sits at its floor, and that is
    # reported (at_bound and scikit-learn's warning), not silenced
    level = CurriculumBO(BOUNDS, LS)
    level.tell(points, [400.0] * len(points), noise_var=100.0)
    d = level.diagnostics()
    assert d["flat"] and "constant_value=lower" in d["at_bound"]
    assert any("close to the specified lower bound" in w for w in d["warnings"])
    curved = CurriculumBO(BOUNDS, LS)
    curved.tell(X, bowl, seed=seeds)
    d = curved.diagnostics()
    assert not d["flat"] and d["p_value"] < 1e-3 and d["test"] == "F" and d["statistic"] > 5
    # the seedless model on a flat objective with a seed offset is flat too
    plain = CurriculumBO(BOUNDS, LS)
    plain.tell(X, constant)
    assert plain.diagnostics()["flat"]


def test_telling_without_seeds_is_unchanged_and_seeds_are_validated():
    rng = np.random.default_rng(3)
    points = warmup_points(BOUNDS, 6)
    y = [bump(p) + rng.standard_normal() for p in points]
    a = CurriculumBO(BOUNDS, LS)
    a.tell(points, y)
    b = CurriculumBO(BOUNDS, LS)
    b.tell(points, y, seed=None)
    assert b.seeds == [None] * 6
    np.testing.assert_array_equal(a.posterior(points)[0], b.posterior(points)[0])
    assert "SeedOffset" not in repr(a.kernel)
    with pytest.raises(ValueError, match=r"seed\[1\] must be None or an integer >= 0; got -2"):
        a.tell(points[:2], y[:2], seed=[0, -2])
    with pytest.raises(ValueError, match="seed must have one label per point"):
        a.tell(points[:2], y[:2], seed=[0, 1, 2])
    with pytest.raises(RuntimeError, match="no diagnostics before a fit"):
        CurriculumBO(BOUNDS, LS).diagnostics()


def test_unbalanced_designs_and_the_latent_prediction():
    """An extra seed on the first point, a point told once on a fresh seed, one told without
    a seed: it fits, and the posterior of the curriculum function carries no seed offset."""
    X = [[10, 110, 210]] * 3 + [[50, 150, 250]] * 2 + [[90, 190, 290]] * 2 + [[30, 130, 230]] * 2
    seeds = [0, 1, 2, 0, 1, 0, 1, 7, None]
    offsets = {0: 100.0, 1: -100.0, 2: 0.0, 7: 0.0, None: 0.0}
    f = {10: 10.0, 50: 30.0, 90: 20.0, 30: 15.0}
    rng = np.random.default_rng(0)
    y = [f[p[0]] + offsets[s] + rng.standard_normal() for p, s in zip(X, seeds)]
    bo = CurriculumBO(BOUNDS, LS)
    bo.tell(X, y, seed=seeds)
    d = bo.diagnostics()
    assert d["seed_sd"] > 30  # the +-100 offsets are found
    mean, _ = bo.posterior([[50, 150, 250], [10, 110, 210]])
    assert abs((mean[0] - mean[1]) - 20.0) < 8.0  # the difference of f, not of the seeds
    assert bo.recommend() == [50, 150, 250]
    assert len(bo.ask(2)) == 2  # fantasies work with the label column


def test_additive_residual_variance_nets_out_seed_offsets():
    groups = ["a", "a", "b", "b", "c", "c"]
    seeds = [0, 1, 0, 1, 0, 1]
    y = [10.0, 20.0, 30.0, 40.0, 50.0, 60.0]  # an exact +10 for seed 1: no noise left
    assert additive_residual_variance(groups, seeds, y) == pytest.approx(0.0, abs=1e-20)
    y2 = [10.0, 20.0, 30.0, 40.0, 50.0, 62.0]
    v = additive_residual_variance(groups, seeds, y2)
    # seed differences per group 10, 10, 12: residual SS = SS(d) / 2 = (8/3) / 2 on 2 dof
    assert v == pytest.approx(2.0 / 3.0, rel=1e-9)
    assert additive_residual_variance(["a", "b"], [0, 1], [1.0, 2.0]) is None  # no dof


def test_the_search_tells_per_seed_values_and_journals_every_fit(tmp_path):
    from search_tasks import InlineExecutor, noisy_bump

    from bocurriculum.search import run_search

    def objective(point, trial_id, seed, attempt):
        return {"objective": noisy_bump(point, seed, 20.0) + (50.0 if seed == 0 else 0.0)}

    opt = CurriculumBO(BOTH_BOUNDS, BOTH_LENGTH_SCALES, n_restarts=5, n_candidates=200)
    with Journal(tmp_path / "j.sqlite") as journal:
        result = run_search(objective, opt, journal, InlineExecutor(1),
                            warmup_points(BOTH_BOUNDS, 3), 2, seeds=(0, 1), progress=False)
        fits = {k: journal.get_meta(f"diagnostics:{k}") for k in ("4", "5", "final")}
    assert all(f is not None for f in fits.values())
    assert fits["final"] == result.diagnostics
    assert fits["final"]["n_observations"] == 10  # 5 trials x 2 seeds, told one by one
    assert fits["final"]["seed_sd"] > 10  # seed 0's +50 is an offset, not noise
    assert len(result.length_scales) == 3


def record(i, point):
    return TrialRecord(id=i, phase="bo", point=tuple(point), seeds=(0,), status="done",
                       objective=0.0, stderr=0.0, runs=(), created=0.0, finished=0.0,
                       error=None)


def test_distinct_top_skips_points_within_one_length_scale_in_every_coordinate():
    ranked = [(record(1, [62, 133, 294]), 5.0), (record(2, [62, 132, 294]), 4.9),
              (record(3, [90, 133, 294]), 4.8), (record(4, [62, 132, 293]), 4.7),
              (record(5, [61, 170, 330]), 4.6)]
    ls = [20.0, 20.0, 20.0]
    top = distinct_top(ranked, 3, 1.0, ls)
    assert [t.id for t, _ in top] == [1, 3, 5]  # 2 and 4 are replicates of 1
    assert [t.id for t, _ in distinct_top(ranked, 3, 0.0, ls)] == [1, 2, 3]
    assert [t.id for t, _ in distinct_top(ranked, 5, 1.0, ls)] == [1, 3, 5]  # fewer exist
    with pytest.raises(ValueError, match="spacing must be a finite number >= 0"):
        distinct_top(ranked, 3, -1.0, ls)
