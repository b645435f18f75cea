"""Comparing two schemes over training seeds, paired by seed where they share seeds.

Every scheme of a study trains with the same final seeds, and runs of one seed are identical
until their first changepoint, so two schemes' scores on one seed are correlated: the seed's
luck is common to both. Resampling the two schemes' seeds independently (as an unpaired
bootstrap does) counts that common luck as noise and, with 5 seeds, its percentile interval
also covers less than it claims (about 84-88% for a nominal 95%). :func:`compare` instead
works on the per-seed differences ``d_s = a_s - b_s`` (paired: both schemes scored on at
least two shared seeds), where the seed's common luck cancels, and where the run scores are
means over the same test tracks, so does the tracks' difficulty. Two estimands:

- ``estimand="median"`` (the default, the one the verdicts use): the median per-seed
  difference, with the distribution-free interval of the sign test: the order statistics
  ``[d_(j), d_(n+1-j)]`` with the largest ``j`` whose coverage ``1 - 2 P(Bin(n, 1/2) < j)``
  is at least ``level``. Its coverage holds for any continuous distribution of the
  differences: skewed ones, and seeds that collapse (a curriculum whose run fails on one seed
  in ten). Five seeds reach at most 93.75% (``[min, max]``) and the interval says so; fewer
  than five give no verdict. Its p-value is the exact two-sided sign test.
- ``estimand="mean"``: the mean per-seed difference with Student's t interval. Exact for
  normal differences and fine for heavy tails, but it covers only about 82-85% for
  right-skewed (lognormal) differences at 5-10 seeds and about 90% when one seed in ten
  collapses (tests/stats/test_paired.py simulates every case at 2,000 repetitions). Where every
  seed's difference is the same (no spread) the t interval has width 0 at any seed count,
  so the sign test's interval, coverage and p-value stand in for it: 2 seeds that agree give
  no verdict, as they do for the median.

Unpaired (no shared seeds, or ``paired=False``) the comparison is of means, by Welch's t with
Welch-Satterthwaite degrees of freedom, whatever the estimand asked for; two schemes
constant over their seeds get the exact permutation test of their separation instead.

``p_improvement`` is the chance that ``a`` beats ``b`` on a training seed both trained with:
paired, the share of shared seeds where it did (ties one half), with the exact
Clopper-Pearson interval (``p_improvement_low``/``_high``); ``P = 1/2`` is the sign test's
null, so it tells the same story as the median's verdict. Unpaired, it is the Mann-Whitney
chance that a random run of ``a`` beats a random run of ``b``, without an interval.

Many comparisons. A report compares several schemes; each verdict at 95% would give a false
"higher" somewhere far more often than 5%. :func:`holm` adjusts the p-values of a family of
comparisons (Holm 1979: the family-wise error stays at ``1 - level``);
:meth:`Comparison.adjusted` gives a comparison its adjusted p-value, and its verdict then
rests on it (the raw interval is still shown). The study's one primary comparison
(``study.primary``) is not adjusted.

Why not rliable here: its intervals are percentile bootstraps, whose coverage at 5 seeds is
the problem above, and it has no paired comparison.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

LEVEL = 0.95
ESTIMANDS = ("median", "mean")
MIN_COVERAGE = 0.93
"""A distribution-free interval below this coverage (four seeds or fewer) gives no verdict."""


@dataclass(frozen=True)
class Comparison:
    """``a - b`` over training seeds.

    Attributes:
        difference: the estimand's estimate (paired median: the median per-seed difference;
            mean: the mean per-seed difference, or unpaired the difference of means).
        low, high: its interval, of coverage ``coverage``.
        p_improvement: the chance that ``a`` beats ``b`` (see the module docstring).
        paired: whether the seeds were paired.
        n: seeds used (paired: shared seeds; unpaired: ``n_a + n_b``).
        correlation: Pearson correlation of the two schemes' scores over shared seeds
            (paired only, None otherwise or where a scheme's scores are constant).
        level: the confidence level asked for.
        estimand: ``"median"`` or ``"mean"``: what ``difference`` and the interval are about.
        coverage: the interval's coverage (``level``, or for the median the exact coverage
            of its order statistics, which can exceed ``level`` or, at five seeds or fewer,
            fall short of it).
        p_value: the two-sided p-value of "no difference" (sign test or t test).
        mean_difference: the mean per-seed (or unpaired) difference, whatever the estimand.
        p_improvement_low, p_improvement_high: the interval of a paired ``p_improvement``.
        p_adjusted: the p-value adjusted for the family of comparisons (:func:`holm`); None
            for a primary or a lone comparison.
    """

    difference: float
    low: float
    high: float
    p_improvement: float
    paired: bool
    n: int
    correlation: float | None = None
    level: float = LEVEL
    estimand: str = "mean"
    coverage: float = LEVEL
    p_value: float = 1.0
    mean_difference: float = math.nan
    p_improvement_low: float | None = None
    p_improvement_high: float | None = None
    p_adjusted: float | None = None

    @property
    def resolved(self) -> bool:
        """Whether the verdict is higher or lower: with ``p_adjusted``, ``p_adjusted < 1 -
        level``; otherwise the interval excludes 0 at a coverage of at least
        :data:`MIN_COVERAGE`."""
        if self.p_adjusted is not None:
            return self.p_adjusted < 1.0 - self.level
        return self.coverage >= MIN_COVERAGE and (self.low > 0 or self.high < 0)

    @property
    def verdict(self) -> str:
        """``higher`` / ``lower`` where resolved (see :attr:`resolved`), else ``not
        resolved`` and why."""
        if self.resolved:
            return "higher" if self.difference > 0 or self.low > 0 else "lower"
        if self.p_adjusted is not None:
            return (f"not resolved (adjusted p = {self.p_adjusted:.2g} >= "
                    f"{1 - self.level:.2g})")
        if self.coverage < MIN_COVERAGE and math.isfinite(self.low):
            return (f"not resolved ({self.n} seeds give a distribution-free interval of only "
                    f"{self.coverage:.1%} coverage)")
        return f"not resolved (the {self.coverage:.1%} interval holds 0)"

    def adjusted(self, p_adjusted: float) -> Comparison:
        """This comparison with a family-adjusted p-value (e.g. from :func:`holm`)."""
        if not 0.0 <= p_adjusted <= 1.0:
            raise ValueError(f"p_adjusted must be in [0, 1]; got {p_adjusted!r}")
        return dataclasses.replace(self, p_adjusted=float(p_adjusted))

    def formatted(self, digits: int = 1) -> str:
        return f"{self.difference:.{digits}f} [{self.low:.{digits}f}, {self.high:.{digits}f}]"

    def formatted_improvement(self, digits: int = 2) -> str:
        """``p [low, high]`` (paired) or ``p`` (unpaired: no interval)."""
        if self.p_improvement_low is None or self.p_improvement_high is None:
            return f"{self.p_improvement:.{digits}f}"
        return (f"{self.p_improvement:.{digits}f} [{self.p_improvement_low:.{digits}f}, "
                f"{self.p_improvement_high:.{digits}f}]")


def _scores(x: Mapping[int, float | Sequence[float]], name: str) -> dict[int, float]:
    if not isinstance(x, Mapping) or not x:
        raise ValueError(f"{name} must be a non-empty mapping of seed -> run score (or "
                         f"per-episode scores); got {x!r}")
    out = {}
    for seed, value in x.items():
        v = np.asarray(value, dtype=float)
        if v.size == 0 or not np.all(np.isfinite(v)):
            raise ValueError(f"{name}[{seed!r}] must be finite scores, at least one; got {value!r}")
        out[int(seed)] = float(v.mean())
    return out


def _check_estimand(estimand: str) -> None:
    if estimand not in ESTIMANDS:
        raise ValueError(f"estimand must be one of {list(ESTIMANDS)}; got {estimand!r}")


def _improvement_matrix(xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """``(n_x, n_y)``: 1 where ``xs[i] > ys[j]``, one half on a tie, else 0 (the
    Mann-Whitney comparisons of every run of ``xs`` with every run of ``ys``)."""
    gt = xs[:, None] > ys[None, :]
    return gt + 0.5 * (xs[:, None] == ys[None, :])


def _t(level: float, df: float) -> float:
    from scipy import special

    return float(special.stdtrit(df, 0.5 + level / 2))


@functools.lru_cache(maxsize=1024)
def sign_interval_index(n: int, level: float = LEVEL) -> tuple[int, float]:
    """``(j, coverage)`` of the sign test's interval ``[d_(j), d_(n+1-j)]`` (1-based order
    statistics) of ``n`` differences: the largest ``j`` whose coverage ``1 - 2 P(Bin(n, 1/2)
    < j)`` is at least ``level``, else ``j = 1`` (``[min, max]``) with its coverage."""
    from scipy import special

    j = 1
    while j + 1 <= (n + 1) // 2 and 1 - 2 * special.bdtr(j, n, 0.5) >= level:
        j += 1
    return j, float(1 - 2 * special.bdtr(j - 1, n, 0.5))


def _sign_p(d: np.ndarray) -> float:
    """The two-sided sign-test p-value, zeros counted against each direction (so it agrees
    with the order-statistic interval: ``p <= 1 - coverage`` where the interval excludes 0)."""
    from scipy import special

    n = d.size
    p_up = special.bdtr(int(np.sum(d <= 0)), n, 0.5)
    p_down = special.bdtr(int(np.sum(d >= 0)), n, 0.5)
    return float(min(1.0, 2.0 * min(p_up, p_down)))


def _clopper_pearson(k_low: int, k_high: int, n: int, level: float) -> tuple[float, float]:
    from scipy import special

    a = (1 - level) / 2
    lo = 0.0 if k_low == 0 else float(special.betaincinv(k_low, n - k_low + 1, a))
    hi = 1.0 if k_high == n else float(special.betaincinv(k_high + 1, n - k_high, 1 - a))
    return lo, hi


def compare(a: Mapping[int, float | Sequence[float]], b: Mapping[int, float | Sequence[float]],
            paired: bool = True, level: float = LEVEL, estimand: str = "median") -> Comparison:
    """Compare scheme ``a`` with scheme ``b`` over training seeds.

    Args:
        a, b: seed -> the run's score, or its per-episode scores on the test tracks (then
            their mean is the run score; pass the same tracks for both schemes).
        paired: pair by seed where the schemes share at least two seeds.
        level: the interval's confidence level, in (0, 1).
        estimand: ``"median"`` (distribution-free) or ``"mean"`` (Student's t) of the paired
            differences; see the module docstring.

    Returns:
        A :class:`Comparison`. With too few runs for an interval (one shared seed and no
        unpaired alternative, or one run per scheme) the interval is infinite.

    Raises:
        ValueError: on empty or non-finite scores, a level outside (0, 1) or an unknown
            estimand.
    """
    from scipy import special

    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1); got {level!r}")
    _check_estimand(estimand)
    sa, sb = _scores(a, "a"), _scores(b, "b")
    shared = sorted(set(sa) & set(sb))
    if paired and len(shared) >= 2:
        x = np.array([sa[s] for s in shared])
        y = np.array([sb[s] for s in shared])
        d = x - y
        n = d.size
        corr = None
        if x.std() > 0 and y.std() > 0:
            corr = float(np.corrcoef(x, y)[0, 1])
        wins, ties = int(np.sum(d > 0)), int(np.sum(d == 0))
        p_win = (wins + 0.5 * ties) / n
        win_lo, win_hi = _clopper_pearson(wins, wins + ties, n, level)
        mean = float(d.mean())
        common = {"p_improvement": p_win, "paired": True, "n": n, "correlation": corr, "level": level,
                      "mean_difference": mean, "p_improvement_low": win_lo,
                      "p_improvement_high": win_hi}
        sd = d.std(ddof=1)
        if estimand == "median" or sd == 0:
            # Without spread (every seed's difference the same) Student's t has no interval:
            # its width is 0 whatever the seed count. The sign test's needs no spread: it
            # says how far n seeds that all agree go (2 seeds: 50%, no verdict).
            j, coverage = sign_interval_index(n, level)
            o = np.sort(d)
            centre = float(np.median(d)) if estimand == "median" else mean
            return Comparison(centre, float(o[j - 1]), float(o[n - j]), estimand=estimand,
                              coverage=coverage, p_value=_sign_p(d), **common)
        half = _t(level, n - 1) * sd / math.sqrt(n)
        p = float(2 * special.stdtr(n - 1, -abs(mean) / (sd / math.sqrt(n))))
        return Comparison(mean, mean - half, mean + half, estimand="mean", coverage=level,
                          p_value=p, **common)
    x, y = np.array(list(sa.values())), np.array(list(sb.values()))
    mean = float(x.mean() - y.mean())
    p_win = float(np.mean(_improvement_matrix(x, y)))
    common = {"p_improvement": p_win, "paired": False, "n": x.size + y.size, "correlation": None,
                  "level": level, "estimand": "mean", "coverage": level, "mean_difference": mean}
    if x.size < 2 or y.size < 2:
        return Comparison(mean, -math.inf, math.inf, **common)
    va, vb = x.var(ddof=1) / x.size, y.var(ddof=1) / y.size
    se = math.sqrt(va + vb)
    if se == 0:
        # Both schemes constant: Welch's interval has width 0 at any seed count. The exact
        # permutation (Mann-Whitney) test of the complete separation needs no spread:
        # p = 2 / C(n_a + n_b, n_a), the point interval's coverage 1 - p (2 + 2 seeds: 67%).
        p = 1.0 if mean == 0 else min(1.0, 2.0 / math.comb(x.size + y.size, x.size))
        return Comparison(mean, mean, mean, p_value=p,
                          **{**common, "coverage": 1.0 - p if mean != 0 else level})
    df = (va + vb) ** 2 / (va ** 2 / (x.size - 1) + vb ** 2 / (y.size - 1))
    half = _t(level, df) * se
    return Comparison(mean, mean - half, mean + half,
                      p_value=float(2 * special.stdtr(df, -abs(mean) / se)), **common)


def holm(p_values: Sequence[float]) -> list[float]:
    """Holm's step-down adjustment of a family of p-values (same order as given): the
    ``i``-th smallest becomes ``max_{k <= i} min(1, (m - k + 1) p_(k))``. Rejecting where
    the adjusted value is below ``alpha`` keeps the family-wise error at ``alpha``."""
    p = np.asarray(p_values, dtype=float)
    if p.ndim != 1 or np.any(~np.isfinite(p)) or np.any((p < 0) | (p > 1)):
        raise ValueError(f"p_values must be probabilities in [0, 1]; got {list(p_values)!r}")
    m = p.size
    order = np.argsort(p, kind="stable")
    steps = np.minimum(1.0, (m - np.arange(m)) * p[order])
    out = np.empty(m)
    out[order] = np.maximum.accumulate(steps)
    return out.tolist()


def compare_family(scores: Mapping[str, Mapping[int, float]],
                   pairs: Sequence[tuple[str, str]], primary: tuple[str, str] | None = None,
                   level: float = LEVEL, estimand: str = "median"
                   ) -> list[tuple[str, str, Comparison, bool]]:
    """Every comparison ``a - b`` of ``pairs`` (``scores``: scheme -> seed -> run score),
    the ``primary`` one as it is and the others Holm-adjusted over themselves (so the primary
    verdict keeps its error rate and the family of the others keeps its family-wise one).

    Returns:
        ``(a, b, comparison, is_primary)`` in the order of ``pairs``, the primary first if
        it is among them; pairs naming a scheme without scores are left out.
    """
    pairs = [tuple(p) for p in pairs if p[0] in scores and p[1] in scores]
    if primary is not None and tuple(primary) in pairs:
        pairs.remove(tuple(primary))
        pairs.insert(0, tuple(primary))
    out = [(a, b, compare(scores[a], scores[b], level=level, estimand=estimand),
            primary is not None and (a, b) == tuple(primary)) for a, b in pairs]
    rest = [i for i, (*_, first) in enumerate(out) if not first]
    if len(rest) > 1 or (rest and len(out) > 1):
        adjusted = holm([out[i][2].p_value for i in rest])
        for i, p in zip(rest, adjusted):
            a, b, c, _ = out[i]
            out[i] = (a, b, c.adjusted(p), False)
    return out
