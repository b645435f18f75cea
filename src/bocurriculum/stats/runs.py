"""Run-level statistics over training seeds, after Agarwal et al. (2021) and ``rliable``.

One training seed is one RL run: a curriculum scheme trained from that seed, then evaluated
on a fixed list of test episodes. For one evaluation set each scheme has a score matrix
``returns`` of shape ``(n_seeds, n_episodes)``; column ``j`` is the same test episode (same
track seed) for every scheme and every seed, so the episodes are paired across schemes. The
*run score* of a seed is the mean of its row.

Intervals over training seeds speak about curricula (another seed would train another
network); intervals over the test episodes of one network per scheme speak only about those
networks. :func:`verdict` words the two differently.

The estimands and intervals are those of Agarwal et al., "Deep Reinforcement Learning at the
Edge of the Statistical Precipice" (NeurIPS 2021), as its library ``rliable`` defines them:
the mean and the interquartile mean (IQM, ``scipy.stats.trim_mean(..., 0.25)`` over all runs)
of the run scores, the probability of improvement P(X > Y) (Mann-Whitney, ties one half),
the performance profile (the fraction of run scores above ``tau``) and the IQM at each point
of a curve; every interval is a 95% percentile bootstrap, *stratified* like ``rliable``'s: the
runs are resampled with replacement independently within each stratum (each column of the
matrix the statistic is computed on; for the ``(n_seeds, 1)`` run scores, a plain bootstrap
over runs), and the probability of improvement resamples the runs of ``x`` and of ``y``
independently. ``tests/stats/test_runs.py`` pins these functions to ``rliable`` 1.2.0's
numbers on fixed data.

They are computed here with NumPy and SciPy rather than by ``rliable``, which was dropped:
its last release (1.2.0) is unmaintained and raises TypeError with ``arch`` 8 and pandas 3
(it held both back); it ignores its ``random_state`` and draws from NumPy's *global*
generator, which forced seeding that generator (not thread-safe); and its Python loop over
resamples cost about half of a report rebuild. Here each bootstrap draws all its index arrays
at once (in bounded chunks) and computes the statistic on all resamples together
(:mod:`bocurriculum.stats.bootstrap`).

Randomness is explicit: every function that bootstraps takes ``seed`` and ``n_boot`` and
draws from its own ``np.random.default_rng(seed)``; the same inputs and seed give the same
numbers, and NumPy's global generator is neither used nor touched.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from bocurriculum.stats.bootstrap import (
    _INDEX_CHUNK_ELEMENTS,
    _check_n_boot,
    _check_seed,
    _chunk_sizes,
    _percentile_interval,
    _stratified_bootstrap,
)
from bocurriculum.stats.paired import _improvement_matrix

KINDS = {
    "curricula": "over training seeds: a claim about curricula",
    "network": ("over test episodes of one network per scheme: a claim about these "
                "networks, not about curricula"),
}
"""What an interval resamples, by ``kind`` of :func:`verdict`, as the verdict words it."""

IQM_CUT = 0.25
"""Proportion cut from each end for the interquartile mean (a 25% trimmed mean)."""

# --------------------------------------------------------------------------- validation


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


# --------------------------------------------------------------------------- statistics


def _flat(stack: np.ndarray) -> np.ndarray:
    """A stack ``(m, ...)`` of score matrices as ``(m, n_scores)``: all runs of all strata."""
    return stack.reshape(stack.shape[0], -1)


def _mean_and_iqm(stack: np.ndarray) -> np.ndarray:
    """``(m, 2)``: the mean (of the per-stratum means) and the IQM over all runs and strata
    (``rliable``'s ``metrics.aggregate_mean`` and ``metrics.aggregate_iqm``) of each matrix
    of the stack ``(m, n_runs, n_strata)``."""
    from scipy.stats import trim_mean

    mean = stack.mean(axis=1).mean(axis=1)
    iqm = trim_mean(_flat(stack), proportiontocut=IQM_CUT, axis=1)
    return np.column_stack([mean, iqm])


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


def aggregate(returns_by_scheme: Mapping[str, np.ndarray], n_boot: int = 2000,
              seed: int = 0) -> dict[str, dict[str, Interval]]:
    """Mean and interquartile mean (IQM) of each scheme's run scores, with 95% CIs.

    The IQM is the 25% trimmed mean of the run scores (``scipy.stats.trim_mean``). The run
    scores form one stratum, an ``(n_seeds, 1)`` matrix, so the stratified bootstrap is a
    plain bootstrap over runs (percentile intervals). Each scheme's bootstrap is seeded by
    ``seed`` alone, so its intervals do not depend on the other schemes passed.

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
        point, low, high = _stratified_bootstrap(returns.mean(axis=1)[:, None], _mean_and_iqm,
                                                 n_boot, seed)
        out[scheme] = {name: Interval(point[i], low[i], high[i])
                       for i, name in enumerate(("mean", "iqm"))}
    return out


def probability_of_improvement(x: np.ndarray, y: np.ndarray, n_boot: int = 2000,
                               seed: int = 0) -> Interval:
    """P(X > Y): the chance that a random run of ``x`` scores above a random run of ``y``.

    Ties count one half: the Mann-Whitney U of the run scores over ``n_x * n_y`` (Agarwal et
    al. 2021; ``rliable``'s ``metrics.probability_of_improvement`` on one task). The interval
    resamples the runs of ``x`` and of ``y`` independently (``rliable``'s stratified
    independent bootstrap); a resample's value is the mean of the pairwise comparisons of
    the runs it drew.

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
    wins = _improvement_matrix(xs, ys)
    rng = np.random.default_rng(seed)
    (n_x, n_y), replicates = wins.shape, []
    for m in _chunk_sizes(n_boot, wins.size):
        ix = rng.integers(0, n_x, size=(m, n_x))
        iy = rng.integers(0, n_y, size=(m, n_y))
        replicates.append(wins[ix[:, :, None], iy[:, None, :]].mean(axis=(1, 2)))
    low, high = _percentile_interval(np.concatenate(replicates))
    return Interval(wins.mean(), low, high)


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
    diffs = []
    for m in _chunk_sizes(n_boot, n_ep + n_a + n_b, _INDEX_CHUNK_ELEMENTS):  # ~50 MB at most
        w_a = rng.multinomial(n_a, np.full(n_a, 1.0 / n_a), size=m)
        w_b = rng.multinomial(n_b, np.full(n_b, 1.0 / n_b), size=m)
        v = rng.multinomial(n_ep, np.full(n_ep, 1.0 / n_ep), size=m)
        col = (w_a @ a) / n_a - (w_b @ b) / n_b  # (m, n_ep): per-episode mean difference
        diffs.append(np.einsum("ij,ij->i", col, v) / n_ep)
    low, high = _percentile_interval(np.concatenate(diffs))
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


def _profile(taus: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    """The statistic of a performance profile: for each matrix of a stack
    ``(m, n_runs, n_strata)``, the fraction of its scores above each tau, ``(m, n_taus)``
    (``rliable``'s ``score_distributions``)."""
    def fraction_above(stack: np.ndarray) -> np.ndarray:
        return np.mean(_flat(stack)[:, :, None] > taus[None, None, :], axis=1)
    return fraction_above


def performance_profiles(returns_by_scheme: Mapping[str, np.ndarray],
                         taus: np.ndarray | None = None, n_boot: int = 2000,
                         seed: int = 0) -> dict[str, Band]:
    """Run-score distributions: the fraction of runs with run score above ``tau``.

    The score distribution of Agarwal et al. (2021) (``rliable``'s
    ``create_performance_profile`` with its default profile) on each scheme's
    ``(n_seeds, 1)`` run scores; the bands are pointwise percentile-bootstrap intervals over
    runs, each scheme seeded by ``seed``.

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
    statistic = _profile(taus)
    out = {}
    for scheme, s in scores.items():
        point, low, high = _stratified_bootstrap(s, statistic, n_boot, seed,
                                                 per_resample=s.size * taus.size)
        out[scheme] = Band(taus, point, low, high)
    return out


def _iqm_per_column(stack: np.ndarray) -> np.ndarray:
    """The IQM over runs of every column of each matrix of a stack
    ``(m, n_runs, n_points)``: ``(m, n_points)`` 25% trimmed means."""
    from scipy.stats import trim_mean

    return trim_mean(stack, proportiontocut=IQM_CUT, axis=1)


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

    The IQM (25% trimmed mean) of each column of a scheme's ``(n_seeds, n_points)`` values
    (the sample-efficiency curve of Agarwal et al. 2021); the points are the strata of the
    bootstrap (runs are resampled within each point independently, as ``rliable`` does), and
    the band is the pointwise percentile interval, each scheme seeded by ``seed``.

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
        point, low, high = _stratified_bootstrap(values, _iqm_per_column, n_boot, seed)
        out[scheme] = Band(x, point, low, high)
    return out
