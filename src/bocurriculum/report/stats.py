"""Statistics of the report: bootstrap confidence intervals, paired differences between
schemes on the same test episodes, and the generated statement on the paper's ordering.

All randomness comes from seeded ``np.random.Generator`` objects: the same seed gives the
same intervals.
"""

from __future__ import annotations

import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from bocurriculum.evaluation.metrics import EpisodeResult
from bocurriculum.report.labels import (
    SCHEME_LABELS,
    bucket_names,
    fmt_signed,
    scheme_rank,
    set_role,
)

COMPARISONS = (("bo", "manual"), ("bo", "default"), ("manual", "default"))
"""Paired comparisons ``(first, second)``: differences are ``first - second``."""
MIN_PAIRS = 6
"""Fewest paired episodes whose bootstrap interval gives a verdict. Below it an interval can
exclude 0 by chance far more often than 5%: it does whenever every difference has the same
sign (often a single repeated value), which ``n`` symmetric differences do with chance
``2^(1-n)`` (5 episodes: 6.25%)."""


def _generator(seed: int | np.random.Generator) -> np.random.Generator:
    if isinstance(seed, np.random.Generator):
        return seed
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer or a numpy Generator; got {seed!r}")
    return np.random.default_rng(int(seed))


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
    if isinstance(n_boot, bool) or not isinstance(n_boot, (int, np.integer)) or n_boot < 1:
        raise ValueError(f"n_boot must be an integer >= 1; got {n_boot!r}")
    rng = _generator(seed)
    n = x.size
    means = np.empty(int(n_boot))
    chunk = max(1, 2_000_000 // n)  # bounds memory at ~16 MB of indices
    for s in range(0, int(n_boot), chunk):
        e = min(int(n_boot), s + chunk)
        means[s:e] = x[rng.integers(0, n, size=(e - s, n))].mean(axis=1)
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


@dataclass(frozen=True)
class PairedDifference:
    """``first - second`` on the same test episodes of one set.

    Attributes:
        set_name: the evaluation set.
        first, second: the schemes compared.
        metric: the per-episode field compared (``episode_return``, ...).
        n: number of paired episodes.
        mean_diff, lo, hi: mean difference and its bootstrap 95% CI.
    """

    set_name: str
    first: str
    second: str
    metric: str
    n: int
    mean_diff: float
    lo: float
    hi: float

    @property
    def resolved(self) -> bool:
        """The CI excludes 0 and rests on at least :data:`MIN_PAIRS` paired episodes."""
        return self.n >= MIN_PAIRS and (self.lo > 0 or self.hi < 0)

    @property
    def why_not(self) -> str:
        """Why an unresolved difference is not resolved (empty where it is resolved)."""
        if self.resolved:
            return ""
        if self.lo <= 0 <= self.hi:
            return "CI contains 0"
        return f"too few episodes: {self.n} paired, a verdict needs {MIN_PAIRS}"

    @property
    def verdict(self) -> str:
        """``first higher``, ``second higher`` (:attr:`resolved`) or ``not resolved`` and
        why."""
        if not self.resolved:
            return f"not resolved ({self.why_not})"
        if self.lo > 0:
            return f"{SCHEME_LABELS.get(self.first, self.first)} higher"
        return f"{SCHEME_LABELS.get(self.second, self.second)} higher"


def pair_episodes(a: Sequence[EpisodeResult], b: Sequence[EpisodeResult]
                  ) -> tuple[list[EpisodeResult], list[EpisodeResult]]:
    """The episodes of ``a`` and ``b`` that are the same test episode, in ``a``'s order.

    Episodes match on their seed and parameters (each rounded to 6 decimals).
    """
    def key(r: EpisodeResult) -> tuple:
        return (r.seed, *((k, round(v, 6)) for k, v in r.psi))

    by_key = {key(r): r for r in b}
    pairs = [(r, by_key[key(r)]) for r in a if key(r) in by_key]
    return [p[0] for p in pairs], [p[1] for p in pairs]


def paired_differences(
    eval_episodes: Mapping[tuple[str, str], Sequence[EpisodeResult]],
    setting: str = "both",
    comparisons: Sequence[tuple[str, str]] = COMPARISONS,
    metric: str = "episode_return",
    n_boot: int = 10_000,
    seed: int = 0,
) -> list[PairedDifference]:
    """Paired differences of every comparison on every set both schemes were evaluated on.

    Each (set, comparison) draws from its own generator, seeded by ``seed`` and the names, so
    a result does not depend on which other comparisons are computed.

    Args:
        eval_episodes: per-episode results by ``(scheme, set_name)``.
        setting: the curriculum setting (orders the sets: hard, its stochastic variant, the
            buckets, easy, others).
        comparisons: ``(first, second)`` pairs.
        metric: an :class:`EpisodeResult` field or property.
        n_boot: bootstrap resamples.
        seed: base seed.

    Returns:
        One :class:`PairedDifference` per (set, comparison) with at least one shared episode.
    """
    sets = {name for _, name in eval_episodes}

    def order(name: str) -> tuple[int, str]:
        base = name.removesuffix("_stochastic")
        role = set_role(base, setting) or ""
        if role == "hard":
            return (0 if base == name else 1, name)
        if role.startswith("bucket"):
            return (2, role)
        return (3 if role == "easy" else 4, name)

    out = []
    for name in sorted(sets, key=order):
        for first, second in comparisons:
            if (first, name) not in eval_episodes or (second, name) not in eval_episodes:
                continue
            a, b = pair_episodes(eval_episodes[(first, name)], eval_episodes[(second, name)])
            if not a:
                continue
            va = np.array([float(getattr(r, metric)) for r in a])
            vb = np.array([float(getattr(r, metric)) for r in b])
            keep = np.isfinite(va) & np.isfinite(vb)
            if not keep.any():
                continue
            rng = np.random.default_rng([seed, zlib.crc32(f"{name}/{first}-{second}/{metric}"
                                                          .encode())])
            mean, lo, hi = paired_bootstrap(va[keep], vb[keep], n_boot, rng)
            out.append(PairedDifference(name, first, second, metric, int(keep.sum()),
                                        mean, lo, hi))
    return out


def ordering_statement(diffs: Sequence[PairedDifference], set_name: str = "hard") -> str:
    """Whether the paper's ordering BO ≥ manual > default holds on ``set_name``, from the CIs.

    The ordering "holds" only when both the BO − manual and the manual − default intervals
    lie above 0, "does not hold" when either lies below 0 (each on at least :data:`MIN_PAIRS`
    paired episodes, :attr:`PairedDifference.resolved`), and is "not resolved" otherwise.
    The intervals are over test episodes of one network per scheme, so this is a claim about
    those networks; the run-level comparison (:mod:`.runstats`) is the one about curricula.
    """
    by = {(d.first, d.second): d for d in diffs if d.set_name == set_name}
    bm, md, bd = by.get(("bo", "manual")), by.get(("manual", "default")), by.get(("bo", "default"))
    if bm is None or md is None:
        missing = [n for n, d in (("BO − manual", bm), ("manual − default", md)) if d is None]
        return (f"The paper's ordering BO ≥ manual > default on the {set_name} set cannot be "
                f"checked: no paired results for {' and '.join(missing)}.")

    def ci(d: PairedDifference) -> str:
        return f"{fmt_signed(d.mean_diff)} [{fmt_signed(d.lo)}, {fmt_signed(d.hi)}] over {d.n} episodes"

    def why(d: PairedDifference) -> str:  # why an unresolved interval gives no verdict
        return ("the interval contains 0" if d.lo <= 0 <= d.hi else
                f"{d.n} paired episodes are too few for a verdict (it needs {MIN_PAIRS})")

    def above(d: PairedDifference) -> bool:
        return d.resolved and d.lo > 0

    def below(d: PairedDifference) -> bool:
        return d.resolved and d.hi < 0

    if above(bm):
        first = f"BO ≥ manual holds, and BO is higher beyond the interval (BO − manual {ci(bm)})"
    elif below(bm):
        first = f"BO ≥ manual does not hold: manual is higher (BO − manual {ci(bm)})"
    else:
        lead = ("the point estimates are equal" if bm.mean_diff == 0 else
                f"the point estimate favours {'BO' if bm.mean_diff > 0 else 'manual'}")
        first = (f"BO ≥ manual is not contradicted, but {why(bm)}, so the data "
                 f"do not resolve the order (BO − manual {ci(bm)}; {lead})")
    if above(md):
        second = f"manual > default holds (manual − default {ci(md)})"
    elif below(md):
        second = f"manual > default does not hold: default is higher (manual − default {ci(md)})"
    else:
        second = (f"manual > default is not established: {why(md)} "
                  f"(manual − default {ci(md)})")
    if above(bm) and above(md):
        verdict = "holds"
    elif below(bm) or below(md):
        verdict = "does not hold"
    elif any(d.lo <= 0 <= d.hi for d in (bm, md) if not d.resolved):
        verdict = "is not resolved (an interval contains 0)"
    else:
        verdict = "is not resolved (too few paired episodes)"
    text = (f"On the {set_name} set the paper's ordering BO ≥ manual > default {verdict} for "
            f"these networks (one trained network per scheme, intervals over test episodes: a "
            f"claim about these networks, not about curricula): {first}; {second}.")
    if bd is not None:
        text += f" For reference, BO − default is {ci(bd)}."
    return text


# --------------------------------------------------------------------- buckets (Fig. 3)
def bucket_rows(
    eval_episodes: Mapping[tuple[str, str], Sequence[EpisodeResult]],
    setting: str = "both",
    n_boot: int = 10_000,
    seed: int = 0,
) -> dict[str, list[tuple[str, float, float, float, int]]]:
    """Mean return per difficulty bucket for each scheme, with bootstrap 95% CIs.

    Returns:
        ``{scheme: [(set_name, mean, lo, hi, n), ...]}`` from easiest to hardest bucket,
        schemes in the paper's order; schemes without bucket results are left out.
    """
    names = bucket_names(sorted({name for _, name in eval_episodes}), setting)
    out: dict[str, list[tuple[str, float, float, float, int]]] = {}
    for scheme in sorted({s for s, _ in eval_episodes}, key=scheme_rank):
        rows = []
        for name in names:
            results = eval_episodes.get((scheme, name))
            if not results:
                continue
            rng = np.random.default_rng([seed, zlib.crc32(f"{name}/{scheme}".encode())])
            mean, lo, hi = bootstrap_mean([r.episode_return for r in results], n_boot, rng)
            rows.append((name, mean, lo, hi, len(results)))
        if rows:
            out[scheme] = rows
    return out
