"""The report's figures, one PNG each, drawn with matplotlib's object API on the Agg canvas.

No ``pyplot``: figures are plain :class:`matplotlib.figure.Figure` objects, so drawing never
touches a GUI backend or global figure state. Each function takes loaded data and an output
path and returns the path written.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from bocurriculum.report import style
from bocurriculum.report.labels import bucket_names, report_words, set_label
from bocurriculum.report.study import PosteriorPair, RunData
from bocurriculum.stats import Band, performance_profiles, sample_efficiency


def smooth(y: Sequence[float] | np.ndarray, window: int) -> np.ndarray:
    """Centred moving average over ``window`` points; edges average the points available.

    Raises:
        ValueError: if ``window < 1``.
    """
    if window < 1:
        raise ValueError(f"the smoothing window must be >= 1 points; got {window}")
    y = np.asarray(y, dtype=float)
    if y.size == 0 or window == 1:
        return y.copy()
    kernel = np.ones(int(window))
    total = np.convolve(y, kernel, mode="same")
    count = np.convolve(np.ones_like(y), kernel, mode="same")
    return total / count


def _x_axis(run: RunData, table: Mapping[str, np.ndarray]) -> tuple[np.ndarray, str]:
    unit = run.curriculum.unit if run.curriculum is not None else "episodes"
    if unit == "timesteps" and "timestep" in table:
        return table["timestep"], "training timesteps"
    if "episode" in table:
        return table["episode"], "training episode"
    return np.arange(len(next(iter(table.values())))), "training episode"


def plot_training_rewards(runs: Mapping[str, RunData], out_path: str | Path,
                          window: int | None = None) -> Path:
    """Figure 2 (left): training return per episode, raw (faint) and smoothed, with the
    curricula's changepoints as dashed vertical lines.

    Args:
        runs: training runs by scheme (the paper shows ``manual`` and ``bo``).
        out_path: the PNG to write.
        window: smoothing window in episodes (default: 1/25 of the longest run, >= 1).

    Raises:
        ValueError: if no run has training episodes.
    """
    runs = {k: v for k, v in runs.items() if len(v.episodes.get("return", ())) > 0}
    if not runs:
        raise ValueError("no training episodes to plot (episodes.csv empty or missing)")
    longest = max(len(r.episodes["return"]) for r in runs.values())
    window = window or max(1, longest // 25)
    fig = style.new_figure(figsize=(7.0, 4.2))
    ax = fig.subplots()
    xlabel = "training episode"
    for scheme in style.ordered(runs):
        run = runs[scheme]
        x, xlabel = _x_axis(run, run.episodes)
        y = run.episodes["return"]
        color = style.color(scheme)
        if window > 1:
            ax.plot(x, y, color=color, alpha=0.18, linewidth=0.7)
            ax.plot(x, smooth(y, window), color=color, linewidth=1.8,
                    label=f"{style.label(scheme)} ({window}-episode mean)")
        else:
            ax.plot(x, y, color=color, linewidth=1.4, marker=style.marker(scheme),
                    markersize=4, markerfacecolor="none", label=style.label(scheme))
        if run.curriculum is not None:
            for i, cp in enumerate(run.curriculum.changepoints):
                ax.axvline(cp, color=color, linestyle="--", linewidth=1.1, alpha=0.9,
                           label=f"{style.label(scheme)} changepoints" if i == 0 else None)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("episode return")
    ax.set_title("Training return per episode")
    ax.grid(alpha=0.3)
    style.legend(ax)
    return style.save_figure(fig, out_path)


def plot_validation(runs: Mapping[str, RunData], out_path: str | Path) -> Path:
    """Figure 2 (right): validation return (mean ± std over the validation episodes) during
    training, for each run.

    Raises:
        ValueError: if no run has validations.
    """
    runs = {k: v for k, v in runs.items() if len(v.evaluations.get("return_mean", ())) > 0}
    if not runs:
        raise ValueError("no validations to plot (evaluations.csv empty or missing)")
    fig = style.new_figure(figsize=(7.0, 4.2))
    ax = fig.subplots()
    xlabel = "training episode"
    for scheme in style.ordered(runs):
        run = runs[scheme]
        x, xlabel = _x_axis(run, run.evaluations)
        mean = run.evaluations["return_mean"]
        std = run.evaluations.get("return_std", np.zeros_like(mean))
        color = style.color(scheme)
        ax.fill_between(x, mean - std, mean + std, color=color, alpha=0.15, linewidth=0)
        ax.plot(x, mean, color=color, marker=style.marker(scheme), markersize=5,
                markerfacecolor="none", linewidth=1.6, label=style.label(scheme))
    ax.set_xlabel(xlabel)
    ax.set_ylabel("validation return (mean ± std)")
    ax.set_title("Validation return during training (hard set, validation seeds)")
    ax.grid(alpha=0.3)
    style.legend(ax)
    return style.save_figure(fig, out_path)


# ---------------------------------------------------------------------------- Figure 3
def plot_buckets(rows: Mapping[str, Sequence[tuple[str, float, float, float, int]]],
                 out_path: str | Path, setting: str = "both") -> Path:
    """Figure 3: mean test return per difficulty level for each scheme, 95% CI error bars.

    Args:
        rows: ``{scheme: [(set_name, mean, lo, hi, n), ...]}`` as
            :func:`bocurriculum.report.tables.bucket_rows` returns.
        out_path: the PNG to write.
        setting: the curriculum setting (for the level labels).

    Raises:
        ValueError: if there is nothing to plot.
    """
    if not any(rows.values()):
        raise ValueError("no bucket results to plot")
    names: list[str] = []
    for scheme_rows in rows.values():
        for r in scheme_rows:
            if r[0] not in names:
                names.append(r[0])
    names = bucket_names(names, setting) or names
    schemes = style.ordered(rows)
    width = 0.8 / len(schemes)
    fig = style.new_figure(figsize=(7.0, 4.2))
    ax = fig.subplots()
    for s, scheme in enumerate(schemes):
        by_name = {r[0]: r for r in rows[scheme]}
        xs, means, err = [], [], [[], []]
        for i, name in enumerate(names):
            if name in by_name:
                _, mean, lo, hi, _ = by_name[name]
                xs.append(i + (s - (len(schemes) - 1) / 2) * width)
                means.append(mean)
                err[0].append(mean - lo)
                err[1].append(hi - mean)
        ax.bar(xs, means, width=width * 0.92, color=style.color(scheme), label=style.label(scheme),
               yerr=np.array(err), capsize=3, error_kw={"elinewidth": 1.0})
    ax.set_xticks(range(len(names)))
    ax.set_xticklabels([set_label(n, setting).replace(" [", "\n[") for n in names], fontsize=8)
    ax.axhline(0, color="black", linewidth=0.6)
    ax.set_ylabel("mean test return (95% CI)")
    ax.set_title(f"Test return per difficulty level ψ = {report_words('symbols')}")
    ax.grid(axis="y", alpha=0.3)
    fig.legend(loc="outside lower center", ncols=min(len(schemes), 3), fontsize=style.FONT_SIZE,
               frameon=False)
    return style.save_figure(fig, out_path)


# --------------------------------------------------------------------------- BO figures
def search_curves(trials: Sequence[Any]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Best-so-far observed mean against trial number, ``{"bo": (n, best), "random": ...}``:
    each search counts its trials from 1, the shared warm-up first, then its own trials in id
    order; a failed trial counts and keeps the best so far."""
    out = {}
    warm = sorted((t for t in trials if t.phase == "warmup"), key=lambda t: t.id)
    for name in ("bo", "random"):
        own = sorted((t for t in trials if t.phase == name), key=lambda t: t.id)
        if not own:
            continue
        values = np.array([t.objective if t.status == "done" and t.objective is not None
                           else -np.inf for t in warm + own], dtype=float)
        best = np.maximum.accumulate(values)
        best[~np.isfinite(best)] = np.nan
        out[name] = (np.arange(1, len(values) + 1), best)
    return out


def plot_search_comparison(trials: Sequence[Any], out_path: str | Path,
                           picks: Mapping[str, float] | None = None,
                           n_warmup: int | None = None,
                           ylabel: str = "objective (validation return)") -> Path:
    """BO against random search with the same budget: each search's best-so-far observed
    mean against trial number (:func:`search_curves`), and the confirmed mean of each
    search's pick (fresh seeds) as a marker after its last trial.

    Args:
        trials: ``TrialRecord``-like objects of the journal (``phase`` ``warmup``, ``bo``,
            ``random`` ...).
        picks: ``{"bo": confirmed mean, "random": confirmed mean}`` (either may be missing).
        n_warmup: the shared warm-up's size, marked by a line.

    Raises:
        ValueError: if the journal has no BO or no random-search trial.
    """
    curves = search_curves(trials)
    if set(curves) != {"bo", "random"}:
        raise ValueError("the journal needs both BO and random-search trials")
    fig = style.new_figure(figsize=(7.0, 4.2))
    ax = fig.subplots()
    colors = {"bo": "#d62728", "random": "#1f77b4"}
    for name, (n, best) in curves.items():
        ax.step(n, best, where="post", color=colors[name], linewidth=1.6,
                label=f"{style.label(name)}: best observed mean so far")
        if picks and picks.get(name) is not None:
            ax.scatter([n[-1] + 0.6], [picks[name]], marker="D", s=50, color=colors[name],
                       edgecolor="black", zorder=4,
                       label=f"{style.label(name)}: its pick, confirmed (fresh seeds)")
    if n_warmup:
        ax.axvline(n_warmup + 0.5, color="gray", linestyle=":", linewidth=1.0)
        ax.text(n_warmup + 0.5, 0.02, " shared warm-up | own trials ",
                transform=ax.get_xaxis_transform(), ha="center", va="bottom", fontsize=8,
                color="gray", bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.8})
    ax.set_xlabel("trial of the search")
    ax.set_ylabel(ylabel)
    ax.set_title("BO against random search, same budget")
    style.legend(ax, loc="lower right")
    ax.grid(alpha=0.3)
    return style.save_figure(fig, out_path)


def plot_bo_progress(trials: Sequence[Any], out_path: str | Path,
                     best_id: int | None = None,
                     ylabel: str = "objective (validation return)") -> Path:
    """Objective (mean ± standard error over seeds) of each trial, warm-up, BO and
    confirmation trials marked apart, with the search's best-so-far line.

    Args:
        trials: ``TrialRecord``-like objects (``id``, ``phase``, ``status``, ``objective``).
        out_path: the PNG to write.
        best_id: the chosen trial, drawn as a star.

    Raises:
        ValueError: if no trial is done.
    """
    trials = [t for t in trials if t.phase in ("warmup", "bo", "confirm")]  # not random's
    done = [t for t in trials if t.status == "done" and t.objective is not None]
    if not done:
        raise ValueError("no finished BO trials to plot")
    done.sort(key=lambda t: t.id)
    fig = style.new_figure(figsize=(7.0, 4.2))
    ax = fig.subplots()
    ids = np.array([t.id for t in done])
    obj = np.array([t.objective for t in done], dtype=float)
    err = np.array([getattr(t, "stderr", None) or 0.0 for t in done], dtype=float)
    for phase, marker, color, label in (("warmup", "s", "#ff7f0e", "warm-up trial"),
                                        ("bo", "o", "#d62728", "BO trial"),
                                        ("confirm", "D", "#2ca02c", "confirmation (fresh seeds)")):
        sel = np.array([t.phase == phase for t in done])
        if sel.any():
            ax.errorbar(ids[sel], obj[sel], yerr=err[sel], fmt=marker, color=color,
                        markersize=6, capsize=2, zorder=3, label=label)
    search = np.array([t.phase != "confirm" for t in done])
    if search.any():
        ax.step(ids[search], np.maximum.accumulate(obj[search]), where="post", color="black",
                linewidth=1.4, label="best mean so far (search)")
    warm = [t.id for t in trials if t.phase == "warmup"]
    bo = [t.id for t in trials if t.phase == "bo"]
    if warm and bo:
        split = (max(warm) + min(bo)) / 2
        ax.axvline(split, color="gray", linestyle=":", linewidth=1.0)
        ax.text(split, 0.02, " warm-up | BO ", transform=ax.get_xaxis_transform(),
                ha="center", va="bottom", fontsize=8, color="gray",
                bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.8})
    failed = [t.id for t in trials if t.status == "failed"]
    if failed:
        ax.scatter(failed, np.full(len(failed), np.nanmin(obj)), marker="x", color="black",
                   s=36, zorder=3, label="failed trial")
    if best_id is not None and best_id in set(ids.tolist()):
        y = obj[ids.tolist().index(best_id)]
        ax.scatter([best_id], [y], marker="*", s=220, color="gold", edgecolor="black",
                   zorder=4, label=f"chosen (trial {best_id})")
    ax.set_xlabel("trial")
    ax.set_ylabel(ylabel)
    ax.set_title("Curriculum search progress")
    ax.xaxis.get_major_locator().set_params(integer=True)
    ax.grid(alpha=0.3)
    style.legend(ax)
    return style.save_figure(fig, out_path)


def plot_posterior(pairs: Sequence[PosteriorPair], out_path: str | Path,
                   X: np.ndarray | None = None, y: np.ndarray | None = None) -> Path:
    """GP posterior mean and std over each pair of changepoints, evaluated points on top.

    Args:
        pairs: the slices, as :func:`bocurriculum.report.study.posterior_pairs` returns.
        out_path: the PNG to write.
        X: evaluated points, shape ``(m, d)``; projected on each pair.
        y: their objectives; the best is drawn as a star.

    Raises:
        ValueError: if ``pairs`` is empty.
    """
    if not pairs:
        raise ValueError("no posterior slices to plot")
    fig = style.new_figure(figsize=(9.0, 3.4 * len(pairs)))
    axes = np.atleast_2d(fig.subplots(len(pairs), 2, squeeze=False))
    X = None if X is None or np.size(X) == 0 else np.atleast_2d(np.asarray(X, float))
    best = int(np.nanargmax(y)) if X is not None and y is not None and np.size(y) else None
    for r, pair in enumerate(pairs):
        i, j = pair.dims
        for c, (values, title, cmap) in enumerate(((pair.mean, "posterior mean", "viridis"),
                                                   (pair.std, "posterior std", "magma"))):
            ax = axes[r, c]
            # values[a, b] is at (grid_i[a], grid_j[b]): x = t_i, y = t_j
            mesh = ax.contourf(pair.grid_i, pair.grid_j, values.T, levels=20, cmap=cmap)
            fig.colorbar(mesh, ax=ax, shrink=0.9)
            if X is not None and X.shape[1] > max(i, j):
                # points on the box's edge are common: draw them unclipped
                ax.scatter(X[:, i], X[:, j], s=22, color="white", edgecolor="black",
                           linewidth=0.8, zorder=3, clip_on=False,
                           label="evaluated points" if r == 0 and c == 0 else None)
                if best is not None:
                    ax.scatter([X[best, i]], [X[best, j]], marker="*", s=200, color="gold",
                               edgecolor="black", zorder=4, clip_on=False,
                               label="best point" if r == 0 and c == 0 else None)
            ax.set_xlabel(f"t{i + 1} (episodes)")
            ax.set_ylabel(f"t{j + 1} (episodes)")
            ax.set_title(f"{title}: t{i + 1} × t{j + 1}", fontsize=10)
    if X is not None:
        fig.legend(loc="outside upper center", ncols=2, fontsize=8, frameon=False)
    return style.save_figure(fig, out_path)


# ------------------------------------------------------- run-level figures (over seeds)


def _display_names(schemes: list[str], labels: Mapping[str, str] | None) -> dict[str, str]:
    if labels is not None and not isinstance(labels, Mapping):
        raise ValueError(f"labels must be a mapping scheme -> display name or None; "
                         f"got {type(labels).__name__}")
    names = {s: str((labels or {}).get(s, s)) for s in schemes}
    if len(set(names.values())) != len(names):
        raise ValueError(f"labels must give distinct display names; got {names}")
    return names


_BAND_ALPHA = 0.15
"""Opacity of the shaded 95% bands."""


def _band_axes(bands: Mapping[str, Band], labels: Mapping[str, str] | None, *,
               step: bool) -> tuple[Any, Any]:
    """A figure with each scheme's ``band.point`` as a line (a post step with ``step``;
    without, its points marked when it has at most 30) over its shaded 95% band."""
    names = _display_names(list(bands), labels)
    colors = style.colors(list(bands))
    fig, ax = style.new_axes((7.0, 4.5))
    where = {"step": "post"} if step else {}
    for scheme, band in bands.items():
        color, label = colors[scheme], names[scheme]
        if step:
            ax.step(band.x, band.point, where="post", color=color, linewidth=1.8, label=label)
        else:
            ax.plot(band.x, band.point, color=color, linewidth=1.8, markersize=4, label=label,
                    marker=style.marker(scheme) if band.x.size <= 30 else "")
        ax.fill_between(band.x, band.low, band.high, color=color, alpha=_BAND_ALPHA,
                        linewidth=0, **where)
    return fig, ax


def plot_performance_profile(returns_by_scheme: Mapping[str, np.ndarray],
                             out_path: str | Path, n_boot: int = 2000, seed: int = 0,
                             labels: Mapping[str, str] | None = None) -> Path:
    """Figure of the run-score distributions of
    :func:`bocurriculum.stats.performance_profiles`.

    One step curve per scheme (the fraction of runs above each ``tau``) over its shaded 95%
    band, in the report's style (:mod:`bocurriculum.report.style`).

    Args:
        returns_by_scheme: scheme -> ``(n_seeds, n_episodes)`` test returns.
        out_path: the PNG to write.
        n_boot: bootstrap resamples (>= 1).
        seed: seed of the resampling (non-negative).
        labels: scheme -> display name; default the scheme.

    Returns:
        The path written.
    """
    bands = performance_profiles(returns_by_scheme, n_boot=n_boot, seed=seed)
    fig, ax = _band_axes(bands, labels, step=True)
    ax.set_xlabel(r"run score $\tau$ (mean test return of a training seed)")
    ax.set_ylabel(r"fraction of runs with score $> \tau$")
    ax.set_yticks([0.0, 0.25, 0.5, 0.75, 1.0])
    ax.set_ylim(-0.03, 1.03)
    ax.grid(alpha=0.3)
    style.legend(ax)
    return style.save_figure(fig, out_path)


def plot_sample_efficiency(curves: Mapping[str, tuple[np.ndarray, np.ndarray]],
                           out_path: str | Path, n_boot: int = 2000, seed: int = 0,
                           labels: Mapping[str, str] | None = None,
                           xlabel: str = "training episode",
                           ylabel: str = "IQM of validation return over seeds") -> Path:
    """Figure of the IQM curves of :func:`bocurriculum.stats.sample_efficiency` with their
    95% bands.

    One line per scheme over its shaded band, on one axes (the ``x`` may differ between
    schemes), in the report's style; points are marked when a curve has at most 30.

    Args:
        curves: scheme -> ``(x, values)``, see
            :func:`bocurriculum.stats.sample_efficiency`.
        out_path: the PNG to write.
        n_boot: bootstrap resamples (>= 1).
        seed: seed of the resampling (non-negative).
        labels: scheme -> display name; default the scheme.
        xlabel, ylabel: axis labels.

    Returns:
        The path written.
    """
    bands = sample_efficiency(curves, n_boot=n_boot, seed=seed)
    fig, ax = _band_axes(bands, labels, step=False)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    style.legend(ax)
    return style.save_figure(fig, out_path)
