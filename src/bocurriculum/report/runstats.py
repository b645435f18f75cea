"""Run-level statistics over training seeds, built on ``rliable``.

One training seed is one RL run: a curriculum scheme trained from that seed, then evaluated
on a fixed list of test episodes. For one evaluation set each scheme has a score matrix
``returns`` of shape ``(n_seeds, n_episodes)``; column ``j`` is the same test episode (same
track seed) for every scheme and every seed, so the episodes are paired across schemes. The
*run score* of a seed is the mean of its row.

Intervals over training seeds speak about curricula (another seed would train another
network); intervals over the test episodes of one network per scheme speak only about those
networks. :func:`verdict` words the two differently.

Randomness is explicit: every function that bootstraps takes ``seed`` and ``n_boot``, and the
same inputs and seed give the same numbers. ``rliable`` 1.2 draws its bootstrap indices from
NumPy's *global* generator (``np.random.choice``) and ignores its ``random_state`` argument,
so its calls run inside :func:`_seeded_global_rng`, which seeds the global generator from
``seed`` and puts the caller's global state back afterwards (not thread-safe).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import scipy.stats
from rliable import library as rly
from rliable import metrics

from bocurriculum.report import style

CONFIDENCE = 0.95
"""Coverage of every interval of this module (percentile bootstrap)."""

KINDS = {
    "curricula": "over training seeds: a claim about curricula",
    "network": ("over test episodes of one network per scheme: a claim about these "
                "networks, not about curricula"),
}
"""What an interval resamples, by ``kind`` of :func:`verdict`, as the verdict words it."""



# --------------------------------------------------------------------------- validation


def _check_n_boot(n_boot: Any) -> int:
    if isinstance(n_boot, bool) or not isinstance(n_boot, (int, np.integer)) or n_boot < 1:
        raise ValueError(f"n_boot must be an integer >= 1; got {n_boot!r}")
    return int(n_boot)


def _check_seed(seed: Any) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer; got {seed!r}")
    return int(seed)


def _score_matrix(returns: Any, name: str) -> np.ndarray:
    """``returns`` as a finite float array of shape ``(n_seeds >= 1, n_episodes >= 1)``."""
    try:
        x = np.asarray(returns, dtype=float)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name} must be a numeric array of shape (n_seeds, n_episodes); "
                         f"got {type(returns).__name__}: {e}") from None
    if x.ndim != 2:
        raise ValueError(f"{name} must be 2-D, (n_seeds, n_episodes); got shape {x.shape}")
    if x.shape[0] < 1 or x.shape[1] < 1:
        raise ValueError(f"{name} needs at least one seed (row) and one episode (column); "
                         f"got shape {x.shape}")
    bad = int(np.sum(~np.isfinite(x)))
    if bad:
        raise ValueError(f"{name} must be finite; got {bad} NaN/inf of {x.size} values")
    return x


def _scheme_matrices(returns_by_scheme: Any, name: str = "returns_by_scheme"
                     ) -> dict[str, np.ndarray]:
    if not isinstance(returns_by_scheme, Mapping) or not returns_by_scheme:
        raise ValueError(f"{name} must be a non-empty mapping scheme -> (n_seeds, n_episodes) "
                         f"array; got {returns_by_scheme!r:.80}")
    return {str(k): _score_matrix(v, f"{name}[{k!r}]") for k, v in returns_by_scheme.items()}


def _display_names(schemes: list[str], labels: Mapping[str, str] | None) -> dict[str, str]:
    if labels is not None and not isinstance(labels, Mapping):
        raise ValueError(f"labels must be a mapping scheme -> display name or None; "
                         f"got {type(labels).__name__}")
    names = {s: str((labels or {}).get(s, s)) for s in schemes}
    if len(set(names.values())) != len(names):
        raise ValueError(f"labels must give distinct display names; got {names}")
    return names


# --------------------------------------------------------------------------- randomness


@contextmanager
def _seeded_global_rng(seed: int) -> Iterator[None]:
    """Seeds NumPy's global generator from ``seed`` inside the block, then restores it.

    ``rliable`` 1.2 (``StratifiedBootstrap.update_indices``) draws with ``np.random.choice``,
    so neither its ``random_state`` argument nor ``arch``'s seeding reaches the draws.
    """
    state = np.random.get_state()
    np.random.seed(int(np.random.SeedSequence(seed).generate_state(1)[0]))
    try:
        yield
    finally:
        np.random.set_state(state)


def _rliable_estimates(scores: np.ndarray | tuple[np.ndarray, ...],
                       func: Callable[..., np.ndarray], n_boot: int, seed: int
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``rly.get_interval_estimates`` on one entry, seeded: ``(point, low, high)`` arrays."""
    with _seeded_global_rng(seed):
        point, ci = rly.get_interval_estimates(
            {"x": scores}, func=func, method="percentile", reps=n_boot,
            confidence_interval_size=CONFIDENCE)
    ci = np.asarray(ci["x"], dtype=float)
    return np.atleast_1d(np.asarray(point["x"], dtype=float)), ci[0], ci[1]


# --------------------------------------------------------------------------- intervals


@dataclass(frozen=True)
class Interval:
    """A point estimate with its 95% confidence interval.

    A percentile-bootstrap interval need not contain its point estimate (an IQM of few runs
    can fall outside it), so only ``low <= high`` is required.

    Attributes:
        point: the estimate on the data.
        low, high: bounds of the interval.
    """

    point: float
    low: float
    high: float

    def __post_init__(self) -> None:
        for field in ("point", "low", "high"):
            value = getattr(self, field)
            if not isinstance(value, (int, float, np.number)) or not math.isfinite(value):
                raise ValueError(f"Interval.{field} must be a finite number; got {value!r}")
            object.__setattr__(self, field, float(value))
        if self.low > self.high:
            raise ValueError(f"Interval needs low <= high; got low={self.low}, high={self.high}")

    def excludes_zero(self) -> bool:
        """Whether 0 lies outside ``[low, high]``."""
        return self.low > 0 or self.high < 0

    def formatted(self, digits: int = 1) -> str:
        """``"point [low, high]"`` with ``digits`` decimals."""
        return f"{self.point:.{digits}f} [{self.low:.{digits}f}, {self.high:.{digits}f}]"

    def __str__(self) -> str:
        return self.formatted(1)


def run_scores(returns: np.ndarray) -> np.ndarray:
    """Run score of every training seed: the mean return over its test episodes.

    Args:
        returns: ``(n_seeds, n_episodes)`` finite test returns, one row per training seed.

    Returns:
        ``(n_seeds,)`` row means.

    Raises:
        ValueError: if ``returns`` is not 2-D, has no row or no column, or is not finite.
    """
    return _score_matrix(returns, "returns").mean(axis=1)


def _mean_and_iqm(scores: np.ndarray) -> np.ndarray:
    return np.array([metrics.aggregate_mean(scores), metrics.aggregate_iqm(scores)])


def aggregate(returns_by_scheme: Mapping[str, np.ndarray], n_boot: int = 2000,
              seed: int = 0) -> dict[str, dict[str, Interval]]:
    """Mean and interquartile mean (IQM) of each scheme's run scores, with 95% CIs.

    The run scores go to ``rliable`` as one task, an ``(n_seeds, 1)`` matrix; its stratified
    bootstrap resamples the runs. Each scheme's bootstrap is seeded by ``seed`` alone, so its
    intervals do not depend on the other schemes passed.

    Args:
        returns_by_scheme: scheme -> ``(n_seeds, n_episodes)`` test returns.
        n_boot: bootstrap resamples (>= 1).
        seed: seed of the resampling (non-negative).

    Returns:
        scheme -> ``{"mean": Interval, "iqm": Interval}``, in input order. With one seed
        the intervals collapse to the point.

    Raises:
        ValueError: on an empty mapping, a bad score matrix, ``n_boot`` or ``seed``.
    """
    data = _scheme_matrices(returns_by_scheme)
    n_boot, seed = _check_n_boot(n_boot), _check_seed(seed)
    out = {}
    for scheme, returns in data.items():
        point, low, high = _rliable_estimates(returns.mean(axis=1)[:, None], _mean_and_iqm,
                                              n_boot, seed)
        out[scheme] = {name: Interval(point[i], low[i], high[i])
                       for i, name in enumerate(("mean", "iqm"))}
    return out


def probability_of_improvement(x: np.ndarray, y: np.ndarray, n_boot: int = 2000,
                               seed: int = 0) -> Interval:
    """P(X > Y): the chance that a random run of ``x`` scores above a random run of ``y``.

    Ties count one half (Mann-Whitney U over ``n_x * n_y``, ``rliable``'s
    ``metrics.probability_of_improvement``). The interval resamples the runs of ``x`` and of
    ``y`` independently (``rliable``'s stratified independent bootstrap).

    Args:
        x, y: ``(n_seeds, n_episodes)`` test returns of two schemes; the numbers of seeds
            may differ.
        n_boot: bootstrap resamples (>= 1).
        seed: seed of the resampling (non-negative).

    Returns:
        The probability with its 95% interval.

    Raises:
        ValueError: on a bad score matrix, ``n_boot`` or ``seed``.
    """
    xs, ys = _score_matrix(x, "x").mean(axis=1), _score_matrix(y, "y").mean(axis=1)
    n_boot, seed = _check_n_boot(n_boot), _check_seed(seed)
    point, low, high = _rliable_estimates(
        (xs[:, None], ys[:, None]),
        lambda sx, sy: np.array([metrics.probability_of_improvement(sx, sy)]), n_boot, seed)
    return Interval(point[0], low[0], high[0])


def paired_run_difference(a: np.ndarray, b: np.ndarray, n_boot: int = 2000,
                          seed: int = 0) -> Interval:
    """Difference of mean returns ``a - b`` with a two-level percentile-bootstrap 95% CI.

    Each replicate resamples the runs (rows) of ``a`` and of ``b`` independently, since they
    are different training runs, and the episodes (columns) once, shared by both, since
    column ``j`` is the same test episode for both. Sharing the columns removes the spread
    of episode difficulty from the difference. Replicates are computed from resampling
    counts: the mean of a resampled matrix is ``w @ a @ v / (n_seeds * n_episodes)`` with
    row counts ``w`` and column counts ``v``.

    Args:
        a, b: ``(n_seeds, n_episodes)`` test returns of two schemes on the same episodes;
            the numbers of seeds may differ.
        n_boot: bootstrap resamples (>= 1).
        seed: seed of the resampling (non-negative).

    Returns:
        ``mean(a) - mean(b)`` with its 95% interval.

    Raises:
        ValueError: on a bad score matrix, different numbers of episodes, ``n_boot`` or
            ``seed``.
    """
    a, b = _score_matrix(a, "a"), _score_matrix(b, "b")
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"a and b must have the same n_episodes (paired columns); "
                         f"got {a.shape[1]} and {b.shape[1]}")
    n_boot, seed = _check_n_boot(n_boot), _check_seed(seed)
    rng = np.random.default_rng(seed)
    (n_a, n_ep), n_b = a.shape, b.shape[0]
    diffs = np.empty(n_boot)
    chunk = max(1, 2_000_000 // (n_ep + n_a + n_b))  # bounds memory at ~50 MB
    for s in range(0, n_boot, chunk):
        m = min(n_boot, s + chunk) - s
        w_a = rng.multinomial(n_a, np.full(n_a, 1.0 / n_a), size=m)
        w_b = rng.multinomial(n_b, np.full(n_b, 1.0 / n_b), size=m)
        v = rng.multinomial(n_ep, np.full(n_ep, 1.0 / n_ep), size=m)
        col = (w_a @ a) / n_a - (w_b @ b) / n_b  # (m, n_ep): per-episode mean difference
        diffs[s:s + m] = np.einsum("ij,ij->i", col, v) / n_ep
    alpha = 100 * (1 - CONFIDENCE) / 2
    low, high = np.percentile(diffs, [alpha, 100 - alpha])
    return Interval(float(a.mean() - b.mean()), float(min(low, high)), float(high))


# --------------------------------------------------------------------------- verdicts


def verdict(interval: Interval, kind: str) -> str:
    """The words on a difference interval: ``higher``, ``lower`` or ``not resolved``.

    Args:
        interval: a difference (first minus second).
        kind: ``"curricula"`` (the interval is over training seeds) or ``"network"`` (over
            the test episodes of one trained network per scheme).

    Returns:
        e.g. ``"higher (over training seeds: a claim about curricula)"``.

    Raises:
        ValueError: on an unknown ``kind``.
    """
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {sorted(KINDS)}; got {kind!r}")
    scope = KINDS[kind]
    if interval.low > 0:
        return f"higher ({scope})"
    if interval.high < 0:
        return f"lower ({scope})"
    return f"not resolved (the 95% interval holds 0; {scope})"


def verdict_probability(interval: Interval) -> str:
    """The words on a probability of improvement: against 0.5, not 0."""
    if interval.low > 0.5:
        return "higher"
    if interval.high < 0.5:
        return "lower"
    return "not resolved (the interval holds 0.5)"


def comparison_rows(returns_by_scheme: Mapping[str, np.ndarray], reference: str = "bo",
                    n_boot: int = 2000, seed: int = 0) -> list[dict[str, Any]]:
    """One row per scheme: its aggregates and, against ``reference``, the comparisons.

    Every comparison uses ``seed`` itself, so a row's intervals equal those of
    :func:`probability_of_improvement` and :func:`paired_run_difference` called directly.

    Args:
        returns_by_scheme: scheme -> ``(n_seeds, n_episodes)`` test returns on the same
            episodes.
        reference: the scheme compared with every other (a key of ``returns_by_scheme``).
        n_boot: bootstrap resamples (>= 1).
        seed: seed of the resampling (non-negative).

    Returns:
        Rows in input order with keys ``scheme``, ``n_seeds``, ``mean``, ``iqm``,
        ``p_improvement`` (P(reference > scheme)), ``difference`` (reference - scheme),
        ``verdict`` (of the difference, over training seeds) and ``verdict_probability``;
        the last four are None on the reference's own row.

    Raises:
        ValueError: if ``reference`` is not a scheme, or on bad inputs as the functions
            above.
    """
    data = _scheme_matrices(returns_by_scheme)
    if reference not in data:
        raise ValueError(f"reference must be one of the schemes {list(data)}; "
                         f"got {reference!r}")
    aggregates = aggregate(data, n_boot, seed)
    ref = data[reference]
    rows = []
    for scheme, returns in data.items():
        row: dict[str, Any] = {"scheme": scheme, "n_seeds": int(returns.shape[0]),
                               **aggregates[scheme], "p_improvement": None,
                               "difference": None, "verdict": None,
                               "verdict_probability": None}
        if scheme != reference:
            if returns.shape[1] != ref.shape[1]:
                raise ValueError(
                    f"returns_by_scheme[{scheme!r}] must have the same n_episodes as the "
                    f"reference {reference!r} (paired columns); got {returns.shape[1]} and "
                    f"{ref.shape[1]}")
            poi = probability_of_improvement(ref, returns, n_boot, seed)
            diff = paired_run_difference(ref, returns, n_boot, seed)
            row.update(p_improvement=poi, difference=diff, verdict=verdict(diff, "curricula"),
                       verdict_probability=verdict_probability(poi))
        rows.append(row)
    return rows


# --------------------------------------------------------------------------- curves


@dataclass(frozen=True)
class Band:
    """A curve with a pointwise 95% band: ``point``, ``low``, ``high`` at each ``x``."""

    x: np.ndarray
    point: np.ndarray
    low: np.ndarray
    high: np.ndarray

    def __post_init__(self) -> None:
        for field in ("x", "point", "low", "high"):
            value = np.array(getattr(self, field), dtype=float)
            if value.shape != np.shape(self.x):
                raise ValueError(f"Band.{field} must have the shape of x {np.shape(self.x)}; "
                                 f"got {value.shape}")
            value.setflags(write=False)
            object.__setattr__(self, field, value)


def _fraction_above(scores: np.ndarray, taus: np.ndarray) -> np.ndarray:
    """Fraction of scores above each tau: ``rly.score_distributions``, vectorised."""
    return np.mean(np.reshape(scores, (-1, 1)) > np.reshape(taus, (1, -1)), axis=0)


def performance_profiles(returns_by_scheme: Mapping[str, np.ndarray],
                         taus: np.ndarray | None = None, n_boot: int = 2000,
                         seed: int = 0) -> dict[str, Band]:
    """Run-score distributions: the fraction of runs with run score above ``tau``.

    Computed by ``rly.create_performance_profile`` on each scheme's ``(n_seeds, 1)`` run
    scores with a vectorised equivalent of its default profile function; the bands are its
    stratified-bootstrap intervals over runs, each scheme seeded by ``seed``.

    Args:
        returns_by_scheme: scheme -> ``(n_seeds, n_episodes)`` test returns.
        taus: thresholds, 1-D; default 101 points spanning all run scores.
        n_boot: bootstrap resamples (>= 1).
        seed: seed of the resampling (non-negative).

    Returns:
        scheme -> :class:`Band` with ``x = taus``, in input order.

    Raises:
        ValueError: on bad score matrices, ``taus``, ``n_boot`` or ``seed``.
    """
    data = _scheme_matrices(returns_by_scheme)
    n_boot, seed = _check_n_boot(n_boot), _check_seed(seed)
    scores = {s: r.mean(axis=1)[:, None] for s, r in data.items()}
    if taus is None:
        allscores = np.concatenate([v.ravel() for v in scores.values()])
        lo, hi = float(allscores.min()), float(allscores.max())
        pad = 0.05 * (hi - lo) if hi > lo else max(1.0, abs(lo)) * 0.05
        taus = np.linspace(lo - pad, hi + pad, 101)
    taus = np.asarray(taus, dtype=float)
    if taus.ndim != 1 or taus.size < 1 or not np.all(np.isfinite(taus)):
        raise ValueError(f"taus must be a non-empty finite 1-D array; got shape {taus.shape}")
    out = {}
    for scheme, s in scores.items():
        with _seeded_global_rng(seed):
            profile, ci = rly.create_performance_profile(
                {scheme: s}, taus, custom_profile_func=_fraction_above, method="percentile",
                reps=n_boot, confidence_interval_size=CONFIDENCE)
        out[scheme] = Band(taus, profile[scheme], ci[scheme][0], ci[scheme][1])
    return out


def _iqm_per_column(scores: np.ndarray) -> np.ndarray:
    """``metrics.aggregate_iqm`` of every column (a 25% trimmed mean), vectorised."""
    return np.atleast_1d(scipy.stats.trim_mean(scores, proportiontocut=0.25, axis=0))


def _curve(curve: Any, name: str) -> tuple[np.ndarray, np.ndarray]:
    if not isinstance(curve, tuple) or len(curve) != 2:
        raise ValueError(f"{name} must be a pair (x, values); got {type(curve).__name__}")
    x = np.asarray(curve[0], dtype=float)
    values = _score_matrix(curve[1], f"{name} values")
    if x.ndim != 1 or x.size != values.shape[1] or not np.all(np.isfinite(x)):
        raise ValueError(f"{name} x must be finite, 1-D, one value per column of values "
                         f"({values.shape[1]}); got shape {x.shape}")
    return x, values


def sample_efficiency(curves: Mapping[str, tuple[np.ndarray, np.ndarray]],
                      n_boot: int = 2000, seed: int = 0) -> dict[str, Band]:
    """IQM over training seeds at each point of a curve, with stratified-bootstrap bands.

    Each scheme's ``(n_seeds, n_points)`` values go to ``rly.get_interval_estimates`` with
    the points as strata (runs are resampled within each point), seeded by ``seed``.

    Args:
        curves: scheme -> ``(x, values)``, ``x`` of shape ``(n_points,)`` (e.g. training
            episode), ``values`` of shape ``(n_seeds, n_points)`` (e.g. validation return
            per seed). The ``x`` may differ between schemes.
        n_boot: bootstrap resamples (>= 1).
        seed: seed of the resampling (non-negative).

    Returns:
        scheme -> :class:`Band`, in input order.

    Raises:
        ValueError: on an empty mapping, a malformed curve, ``n_boot`` or ``seed``.
    """
    if not isinstance(curves, Mapping) or not curves:
        raise ValueError(f"curves must be a non-empty mapping scheme -> (x, values); "
                         f"got {curves!r:.80}")
    data = {str(k): _curve(v, f"curves[{k!r}]") for k, v in curves.items()}
    n_boot, seed = _check_n_boot(n_boot), _check_seed(seed)
    out = {}
    for scheme, (x, values) in data.items():
        point, low, high = _rliable_estimates(values, _iqm_per_column, n_boot, seed)
        out[scheme] = Band(x, point, low, high)
    return out


# --------------------------------------------------------------------------- figures


_FONTS = {"labelsize": "medium", "ticklabelsize": "medium"}


def plot_performance_profile(returns_by_scheme: Mapping[str, np.ndarray],
                             out_path: str | Path, n_boot: int = 2000, seed: int = 0,
                             labels: Mapping[str, str] | None = None) -> Path:
    """Figure of the run-score distributions of :func:`performance_profiles`.

    Drawn by ``rliable``'s ``plot_utils.plot_performance_profiles`` on an Agg figure.

    Args:
        returns_by_scheme: scheme -> ``(n_seeds, n_episodes)`` test returns.
        out_path: the PNG to write.
        n_boot: bootstrap resamples (>= 1).
        seed: seed of the resampling (non-negative).
        labels: scheme -> display name; default the scheme.

    Returns:
        The path written.
    """
    from rliable import plot_utils  # imports seaborn: only when drawing

    bands = performance_profiles(returns_by_scheme, n_boot=n_boot, seed=seed)
    names = _display_names(list(bands), labels)
    colors = style.colors(list(bands))
    fig, ax = style.new_axes((7.0, 4.5))
    plot_utils.plot_performance_profiles(
        {names[s]: b.point for s, b in bands.items()}, next(iter(bands.values())).x,
        performance_profile_cis={names[s]: (b.low, b.high) for s, b in bands.items()},
        ax=ax, colors={names[s]: colors[s] for s in bands},
        xlabel=r"run score $\tau$ (mean test return of a training seed)",
        ylabel=r"fraction of runs with score $> \tau$", legend=False, **_FONTS)
    style.legend(ax)
    return style.save_figure(fig, out_path)


def plot_sample_efficiency(curves: Mapping[str, tuple[np.ndarray, np.ndarray]],
                           out_path: str | Path, n_boot: int = 2000, seed: int = 0,
                           labels: Mapping[str, str] | None = None,
                           xlabel: str = "training episode",
                           ylabel: str = "IQM of validation return over seeds") -> Path:
    """Figure of the IQM curves of :func:`sample_efficiency` with their 95% bands.

    Each scheme is drawn by ``rliable``'s ``plot_utils.plot_sample_efficiency_curve`` on a
    shared Agg axes (one call per scheme, so the ``x`` may differ).

    Args:
        curves: scheme -> ``(x, values)``, see :func:`sample_efficiency`.
        out_path: the PNG to write.
        n_boot: bootstrap resamples (>= 1).
        seed: seed of the resampling (non-negative).
        labels: scheme -> display name; default the scheme.
        xlabel, ylabel: axis labels.

    Returns:
        The path written.
    """
    from rliable import plot_utils  # imports seaborn: only when drawing

    bands = sample_efficiency(curves, n_boot=n_boot, seed=seed)
    names = _display_names(list(bands), labels)
    colors = style.colors(list(bands))
    fig, ax = style.new_axes((7.0, 4.5))
    for scheme, band in bands.items():
        name = names[scheme]
        plot_utils.plot_sample_efficiency_curve(
            band.x, {name: band.point}, {name: (band.low, band.high)}, algorithms=[name],
            colors={name: colors[scheme]}, ax=ax, xlabel=xlabel, ylabel=ylabel,
            marker="o" if band.x.size <= 30 else "", linewidth=1.8, **_FONTS)
    style.legend(ax)
    return style.save_figure(fig, out_path)
