"""Percentile bootstraps: of a mean and of a paired mean difference over test episodes, and
the stratified bootstrap that the run-level statistics (:mod:`bocurriculum.stats.runs`)
compute their intervals with.

All randomness comes from seeded ``np.random.Generator`` objects: the same seed gives the
same intervals, and NumPy's global generator is neither used nor touched. Each bootstrap
draws the indices of many resamples at once, in chunks of bounded size, and computes the
statistic on all of them together.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from bocurriculum.stats.paired import LEVEL

CONFIDENCE = LEVEL
"""Coverage of every bootstrap interval (percentile bootstrap)."""

MIN_PAIRS = 6
"""Fewest paired episodes whose bootstrap interval gives a verdict. Below it an interval can
exclude 0 by chance far more often than 5%: it does whenever every difference has the same
sign (often a single repeated value), which ``n`` symmetric differences do with chance
``2^(1-n)`` (5 episodes: 6.25%)."""

_CHUNK_ELEMENTS = 4_000_000
"""Bound on the elements of one chunk of resampled data (about 32 MB of float64)."""

_INDEX_CHUNK_ELEMENTS = 2_000_000
"""The bound of the episode bootstraps and of the paired run difference (about 16 MB of
indices)."""


# --------------------------------------------------------------------------- validation


def _check_n_boot(n_boot: Any) -> int:
    if isinstance(n_boot, bool) or not isinstance(n_boot, (int, np.integer)) or n_boot < 1:
        raise ValueError(f"n_boot must be an integer >= 1; got {n_boot!r}")
    return int(n_boot)


def _check_seed(seed: Any, alternative: str = "") -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer{alternative}; got {seed!r}")
    return int(seed)


def _generator(seed: int | np.random.Generator) -> np.random.Generator:
    """``seed`` itself where it is a generator, else ``np.random.default_rng(seed)``."""
    if isinstance(seed, np.random.Generator):
        return seed
    return np.random.default_rng(_check_seed(seed, " or a numpy Generator"))


# --------------------------------------------------------------------------- resampling


def _chunk_sizes(n_boot: int, per_resample: int, elements: int | None = None) -> list[int]:
    """Sizes of the chunks that ``n_boot`` resamples are drawn in: each chunk holds at most
    ``elements`` (default :data:`_CHUNK_ELEMENTS`) elements when one resample costs
    ``per_resample``."""
    step = max(1, (_CHUNK_ELEMENTS if elements is None else elements) // max(1, per_resample))
    return [min(step, n_boot - start) for start in range(0, n_boot, step)]


def _percentile_interval(replicates: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The 95% percentile interval of each column of ``replicates`` ``(n_boot, k)``.

    The same quantiles as ``rliable`` (``arch``'s ``conf_int(method="percentile")``):
    ``np.percentile`` with linear interpolation at ``(1 - CONFIDENCE) / 2`` and its
    complement.
    """
    alpha = (1.0 - CONFIDENCE) / 2
    low, high = np.percentile(replicates, [100 * alpha, 100 * (1 - alpha)], axis=0)
    return low, high


def _stratified_bootstrap(scores: np.ndarray,
                          statistic: Callable[[np.ndarray], np.ndarray], n_boot: int,
                          seed: int, per_resample: int | None = None
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(point, low, high)`` of ``statistic`` with its stratified-bootstrap 95% interval.

    ``scores`` is ``(n_runs, n_strata)``; a resample draws, within every stratum (column)
    independently, ``n_runs`` runs with replacement: ``resample[i, j] = scores[idx[i, j], j]``
    (``rliable``'s ``StratifiedBootstrap`` without task bootstrap). ``statistic`` maps a stack
    ``(m, n_runs, n_strata)`` of matrices to ``(m, k)``; the point estimate is it on
    ``scores`` itself. The draws come from ``np.random.default_rng(seed)``, all the indices
    of a chunk at once; ``per_resample`` (default ``scores.size``) is the size of the
    largest intermediate array of one resample, which bounds a chunk.
    """
    rng = np.random.default_rng(seed)
    n_runs, n_strata = scores.shape
    columns = np.arange(n_strata)
    replicates = [statistic(scores[rng.integers(0, n_runs, size=(m, n_runs, n_strata)),
                                   columns])
                  for m in _chunk_sizes(n_boot, per_resample or scores.size)]
    low, high = _percentile_interval(np.concatenate(replicates, axis=0))
    return statistic(scores[None])[0], low, high


# --------------------------------------------------------------------------- episodes


def bootstrap_mean(x: Sequence[float] | np.ndarray, n_boot: int = 10_000,
                   seed: int | np.random.Generator = 0) -> tuple[float, float, float]:
    """Mean of ``x`` with a percentile-bootstrap 95% confidence interval.

    Args:
        x: the sample, at least one finite value.
        n_boot: bootstrap resamples (>= 1).
        seed: seed or generator of the resampling.

    Returns:
        ``(mean, lo, hi)``.

    Raises:
        ValueError: on an empty or non-finite sample or ``n_boot < 1``.
    """
    x = np.asarray(x, dtype=float).ravel()
    if x.size == 0:
        raise ValueError("the sample is empty; bootstrap needs at least one value")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"the sample must be finite; got {int(np.sum(~np.isfinite(x)))} NaN/inf")
    n_boot = _check_n_boot(n_boot)
    rng = _generator(seed)
    n = x.size
    means = np.concatenate([x[rng.integers(0, n, size=(m, n))].mean(axis=1)
                            for m in _chunk_sizes(n_boot, n, _INDEX_CHUNK_ELEMENTS)])
    lo, hi = np.percentile(means, [2.5, 97.5])
    return float(x.mean()), float(lo), float(hi)


def paired_bootstrap(a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray,
                     n_boot: int = 10_000, seed: int | np.random.Generator = 0
                     ) -> tuple[float, float, float]:
    """Mean paired difference ``a - b`` with a percentile-bootstrap 95% CI.

    Episode ``k`` of ``a`` and of ``b`` must be the same test episode (same track seed and
    psi); the episodes are resampled with replacement as pairs.

    Args:
        a, b: per-episode values of two policies, same length.
        n_boot: bootstrap resamples (>= 1).
        seed: seed or ``np.random.Generator``; the same seed gives the same interval.

    Returns:
        ``(mean_diff, lo, hi)``.

    Raises:
        ValueError: if the lengths differ, a sample is empty or not finite, or ``n_boot < 1``.
    """
    a = np.asarray(a, dtype=float).ravel()
    b = np.asarray(b, dtype=float).ravel()
    if a.shape != b.shape:
        raise ValueError(
            f"paired samples must have the same length (one value per shared test episode); "
            f"got {a.size} and {b.size}"
        )
    return bootstrap_mean(a - b, n_boot, seed)
