"""Figure functions: each writes a valid PNG and refuses empty input clearly."""

from __future__ import annotations

from types import SimpleNamespace

import matplotlib.image as mpimg
import numpy as np
import pytest
from fake_study import BEST_TRIAL

from bocurriculum.report import carracing as carracing_report
from bocurriculum.report import figures, style
from bocurriculum.report.build import run_matrices, validation_curves
from bocurriculum.report.labels import SCHEME_LABELS
from bocurriculum.report.study import load_study, posterior_arrays, posterior_pairs
from bocurriculum.stats import performance_profiles, sample_efficiency


def _check(path):
    image = mpimg.imread(path)
    assert image.ndim == 3 and image.shape[0] > 100 and np.ptp(image[..., :3]) > 0


def test_plot_tracks(tmp_path):
    out = carracing_report.plot_tracks([0.31, 0.71], [0.05, 0.13], [5], tmp_path / "t.png", pixels=150)
    _check(out)
    with pytest.raises(ValueError, match="same length"):
        carracing_report.plot_tracks([0.31], [0.05, 0.1], [1], tmp_path / "x.png")
    with pytest.raises(ValueError, match="at least one"):
        carracing_report.plot_tracks([0.31], [0.05], [], tmp_path / "x.png")


def test_smooth():
    y = np.arange(10.0)
    assert np.allclose(figures.smooth(y, 3)[1:-1], y[1:-1])
    assert figures.smooth(y, 3)[0] == pytest.approx(0.5)  # edge: mean of what exists
    with pytest.raises(ValueError, match="window"):
        figures.smooth(y, 0)


def test_empty_inputs_are_refused(tmp_path):
    with pytest.raises(ValueError, match="no training episodes"):
        figures.plot_training_rewards({}, tmp_path / "a.png")
    with pytest.raises(ValueError, match="no validations"):
        figures.plot_validation({}, tmp_path / "a.png")
    with pytest.raises(ValueError, match="no bucket"):
        figures.plot_buckets({}, tmp_path / "a.png")
    with pytest.raises(ValueError, match="no finished BO trials"):
        figures.plot_bo_progress([SimpleNamespace(id=1, phase="warmup", status="failed",
                                                  objective=None)], tmp_path / "a.png")
    with pytest.raises(ValueError, match="no posterior"):
        figures.plot_posterior([], tmp_path / "a.png")


def test_posterior_from_the_real_optimizer(tmp_path):
    # Imported here, not skipped: a change of the optimiser's API must fail this test.
    from bocurriculum.search import BOConfig, CurriculumBO, posterior_grid

    bo = CurriculumBO.from_config(BOConfig(
        bounds=[(150, 250), (330, 450), (730, 830)], length_scales=[19.9, 26.5, 21.15]))
    bo.tell([[160, 340, 740], [200, 400, 780], [240, 440, 820]], [300.0, 420.0, 350.0])
    grids = [posterior_grid(bo, dims, n=12) for dims in ((0, 1), (0, 2), (1, 2))]
    arrays = posterior_arrays(grids, bo.X, bo.y)
    np.savez(tmp_path / "posterior.npz", **arrays)
    with np.load(tmp_path / "posterior.npz") as data:
        pairs = posterior_pairs({k: data[k] for k in data.files})
    assert [p.dims for p in pairs] == [(0, 1), (0, 2), (1, 2)]
    assert pairs[0].mean.shape == (12, 12)
    _check(figures.plot_posterior(pairs, tmp_path / "p.png", arrays["X"], arrays["y"]))


def test_figures_from_the_study(study_dir, tmp_path):
    study = load_study(study_dir)
    _check(figures.plot_training_rewards(study.runs, tmp_path / "train.png", window=5))
    _check(figures.plot_validation({"manual": study.runs["manual"]}, tmp_path / "val.png"))
    _check(figures.plot_bo_progress(study.trials, tmp_path / "bo.png", best_id=BEST_TRIAL))


def test_run_level_figures_from_the_study(study_dir, tmp_path):
    """The report's adapters (per-seed matrices, validation curves) feed the run-level plots."""
    study = load_study(study_dir)
    data = run_matrices(study, "hard")
    _check(figures.plot_performance_profile(data, tmp_path / "profile.png", n_boot=50,
                                            labels=SCHEME_LABELS))
    _check(figures.plot_sample_efficiency(validation_curves(study), tmp_path / "eff.png",
                                          n_boot=50, labels=SCHEME_LABELS))


def test_bucket_bars_stand_at_each_schemes_mean_with_its_interval(tmp_path, monkeypatch):
    drawn = []
    save = style.save_figure
    monkeypatch.setattr(style, "save_figure",
                        lambda fig, path: drawn.append(fig) or save(fig, path))
    rows = {"default": [("bucket1", 120.0, 100.0, 150.0, 8), ("bucket2", -30.0, -60.0, 5.0, 8)],
            "manual": [("bucket1", 300.0, 250.0, 320.0, 8)]}
    figures.plot_buckets(rows, tmp_path / "b.png")
    (ax,) = drawn[0].axes
    bars = [(p.get_facecolor(), round(p.get_height(), 6)) for p in ax.patches]
    heights = {}
    for color, h in bars:
        heights.setdefault(color, []).append(h)
    assert sorted(heights.values()) == [[120.0, -30.0], [300.0]]
    # error bars from lo to hi around each mean
    segments = sorted(tuple(np.round(seg[:, 1], 6)) for c in ax.collections
                      for seg in c.get_segments())
    assert segments == [(-60.0, 5.0), (100.0, 150.0), (250.0, 320.0)]


# ------------------------------------------------- run-level figures (bocurriculum.stats)


def test_plot_performance_profile_writes_png(tmp_path):
    rng = np.random.default_rng(8)
    data = {"default": rng.normal(0, 1, (5, 6)), "bo": rng.normal(1, 1, (4, 6)),
            "single": rng.normal(0.5, 1, (1, 6))}
    out = figures.plot_performance_profile(data, tmp_path / "sub" / "profile.png", n_boot=200,
                                           seed=0, labels={"bo": "BO curriculum"})
    assert out == tmp_path / "sub" / "profile.png"
    _check(out)
    with pytest.raises(ValueError, match="labels.*distinct"):
        figures.plot_performance_profile(data, tmp_path / "x.png", n_boot=10,
                                         labels={"bo": "default"})


def test_plot_sample_efficiency_writes_png(tmp_path):
    rng = np.random.default_rng(9)
    curves = {"bo": (np.arange(6) * 100.0, rng.normal(size=(4, 6)).cumsum(axis=1)),
              "manual": (np.arange(9) * 70.0, rng.normal(size=(3, 9)).cumsum(axis=1)),
              "default": (np.arange(4) * 150.0, rng.normal(size=(1, 4)))}  # one seed
    out = figures.plot_sample_efficiency(curves, tmp_path / "eff.png", n_boot=200, seed=0,
                                         labels={"bo": "BO"})
    _check(out)


def _drawn_axes(monkeypatch, plot, *args, **kwargs):
    drawn = []
    save = style.save_figure
    monkeypatch.setattr(style, "save_figure",
                        lambda fig, path: drawn.append(fig) or save(fig, path))
    plot(*args, **kwargs)
    (ax,) = drawn[0].axes
    return ax


def test_profile_figure_draws_each_band(monkeypatch, tmp_path):
    rng = np.random.default_rng(15)
    data = {"default": rng.normal(0, 1, (5, 6)), "bo": rng.normal(1, 1, (4, 6))}
    ax = _drawn_axes(monkeypatch, figures.plot_performance_profile, data, tmp_path / "p.png",
                     n_boot=100, seed=2, labels={"bo": "BO curriculum"})
    bands = performance_profiles(data, n_boot=100, seed=2)
    lines = {line.get_label(): line for line in ax.get_lines()}
    assert sorted(lines) == ["BO curriculum", "default"]
    assert lines["BO curriculum"].get_drawstyle() == "steps-post"
    np.testing.assert_allclose(lines["BO curriculum"].get_ydata(), bands["bo"].point)
    assert lines["default"].get_color() == style.color("default")
    assert len(ax.collections) == 2  # one shaded band per scheme
    band_y = ax.collections[1].get_paths()[0].vertices[:, 1]
    assert band_y.min() == pytest.approx(bands["bo"].low.min())
    assert band_y.max() == pytest.approx(bands["bo"].high.max())
    assert ax.get_xlabel() == r"run score $\tau$ (mean test return of a training seed)"
    assert ax.get_ylabel() == r"fraction of runs with score $> \tau$"
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["default", "BO curriculum"]


def test_sample_efficiency_figure_draws_each_band(monkeypatch, tmp_path):
    rng = np.random.default_rng(16)
    curves = {"bo": (np.arange(6) * 100.0, rng.normal(size=(4, 6)).cumsum(axis=1)),
              "manual": (np.arange(9) * 70.0, rng.normal(size=(3, 9)).cumsum(axis=1))}
    ax = _drawn_axes(monkeypatch, figures.plot_sample_efficiency, curves, tmp_path / "e.png",
                     n_boot=100, seed=2, labels={"bo": "BO"}, xlabel="episode", ylabel="IQM")
    bands = sample_efficiency(curves, n_boot=100, seed=2)
    lines = {line.get_label(): line for line in ax.get_lines()}
    assert sorted(lines) == ["BO", "manual"]
    np.testing.assert_allclose(lines["manual"].get_xdata(), curves["manual"][0])
    np.testing.assert_allclose(lines["manual"].get_ydata(), bands["manual"].point)
    assert len(ax.collections) == 2
    band_y = ax.collections[0].get_paths()[0].vertices[:, 1]
    assert band_y.min() == pytest.approx(bands["bo"].low.min())
    assert band_y.max() == pytest.approx(bands["bo"].high.max())
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("episode", "IQM")


def test_run_level_figures_leave_numpys_global_generator_alone(tmp_path):
    rng = np.random.default_rng(14)
    data = {"bo": rng.normal(size=(5, 6)), "default": rng.normal(size=(4, 6))}
    np.random.seed(21)
    state = np.random.get_state()
    figures.plot_performance_profile(data, tmp_path / "p.png", n_boot=50, seed=1)
    figures.plot_sample_efficiency({"bo": (np.arange(5.0), rng.normal(size=(4, 5)))},
                                   tmp_path / "e.png", n_boot=50, seed=1)
    after = np.random.get_state()
    assert after[0] == state[0] and after[2:] == state[2:]
    np.testing.assert_array_equal(after[1], state[1])
