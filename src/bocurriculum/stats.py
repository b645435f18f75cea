"""Comparing two schemes over training seeds, paired by seed where they share seeds.

Every scheme of a study trains with the same final seeds, and runs of one seed are identical
until their first changepoint, so two schemes' scores on one seed are correlated: the seed's
luck is common to both. Resampling the two schemes' seeds independently (as an unpaired
bootstrap does) counts that common luck as noise and, with 5 seeds, its percentile interval
also covers less than it claims (about 84-88% for a nominal 95%). :func:`compare` instead:

- **paired** (both schemes scored on at least two shared seeds): the per-seed differences
  ``d_s = a_s - b_s`` and Student's t interval of their mean, ``mean(d) +- t(n-1) sd(d)/sqrt(n)``.
  The seed's common luck cancels inside each ``d_s``; where the run scores are means over the
  same test tracks, so does the tracks' difficulty. The interval is exact for normal
  differences and holds its coverage for heavy-tailed ones (the tests simulate both, at 5
  seeds);
- **unpaired** (no shared seeds, or ``paired=False``): Welch's t interval of the difference of
  means, with Welch-Satterthwaite degrees of freedom.

``p_improvement`` is the chance that ``a`` beats ``b``: paired, the fraction of shared seeds
where it did (ties one half); unpaired, the Mann-Whitney probability over all pairs of runs.
A verdict says higher or lower only when the interval excludes 0.

Why not rliable here: its intervals are percentile bootstraps, whose coverage at 5 seeds is
the problem above, and it has no paired comparison. rliable stays for what it does well, the
IQM and the performance profiles (``bocurriculum.report.runstats``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

LEVEL = 0.95


@dataclass(frozen=True)
class Comparison:
    """``a - b`` over training seeds.

    Attributes:
        difference: mean of ``a`` minus mean of ``b`` (paired: the mean per-seed difference).
        low, high: its ``level`` confidence interval.
        p_improvement: the chance that ``a`` beats ``b`` (see the module docstring).
        paired: whether the seeds were paired.
        n: seeds used (paired: shared seeds; unpaired: ``n_a + n_b``).
        correlation: Pearson correlation of the two schemes' scores over shared seeds
            (paired only, None otherwise or where a scheme's scores are constant).
        level: the interval's confidence level.
    """

    difference: float
    low: float
    high: float
    p_improvement: float
    paired: bool
    n: int
    correlation: float | None = None
    level: float = LEVEL

    @property
    def verdict(self) -> str:
        """``higher`` / ``lower`` where the interval excludes 0, else ``not resolved``."""
        if self.low > 0:
            return "higher"
        if self.high < 0:
            return "lower"
        return f"not resolved (the {self.level:.0%} interval holds 0)"

    def formatted(self, digits: int = 1) -> str:
        return f"{self.difference:.{digits}f} [{self.low:.{digits}f}, {self.high:.{digits}f}]"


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


def _t(level: float, df: float) -> float:
    from scipy import stats

    return float(stats.t.ppf(0.5 + level / 2, df))


def compare(a: Mapping[int, float | Sequence[float]], b: Mapping[int, float | Sequence[float]],
            paired: bool = True, level: float = LEVEL) -> Comparison:
    """Compare scheme ``a`` with scheme ``b`` over training seeds.

    Args:
        a, b: seed -> the run's score, or its per-episode scores on the test tracks (then
            their mean is the run score; pass the same tracks for both schemes).
        paired: pair by seed where the schemes share at least two seeds.
        level: the interval's confidence level, in (0, 1).

    Returns:
        A :class:`Comparison`. With too few runs for an interval (one shared seed and no
        unpaired alternative, or one run per scheme) the interval is infinite.

    Raises:
        ValueError: on empty or non-finite scores, or a level outside (0, 1).
    """
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1); got {level!r}")
    sa, sb = _scores(a, "a"), _scores(b, "b")
    shared = sorted(set(sa) & set(sb))
    if paired and len(shared) >= 2:
        x = np.array([sa[s] for s in shared])
        y = np.array([sb[s] for s in shared])
        d = x - y
        n = d.size
        half = _t(level, n - 1) * d.std(ddof=1) / math.sqrt(n)
        corr = None
        if x.std() > 0 and y.std() > 0:
            corr = float(np.corrcoef(x, y)[0, 1])
        p = float(np.mean((d > 0) + 0.5 * (d == 0)))
        mean = float(d.mean())
        return Comparison(mean, mean - half, mean + half, p, True, n, corr, level)
    x, y = np.array(list(sa.values())), np.array(list(sb.values()))
    mean = float(x.mean() - y.mean())
    p = float(np.mean((x[:, None] > y[None, :]) + 0.5 * (x[:, None] == y[None, :])))
    if x.size < 2 or y.size < 2:
        return Comparison(mean, -math.inf, math.inf, p, False, x.size + y.size, None, level)
    va, vb = x.var(ddof=1) / x.size, y.var(ddof=1) / y.size
    se = math.sqrt(va + vb)
    if se == 0:
        return Comparison(mean, mean, mean, p, False, x.size + y.size, None, level)
    df = (va + vb) ** 2 / (va ** 2 / (x.size - 1) + vb ** 2 / (y.size - 1))
    half = _t(level, df) * se
    return Comparison(mean, mean - half, mean + half, p, False, x.size + y.size, None, level)


POWER = 0.8
#: The sd of one seed's paired difference between two schemes that planning assumes when the
#: output directory has no runs to measure it from (``study.detect_sd``). Measured on state
#: observations: about 50 at the gate's 1000 episodes (PPO-Default - manual, 10 seeds) and
#: about 120 at the quick budget's 400 (BO - PPO-Default, 5 seeds); docs/results.md.
DEFAULT_DIFFERENCE_SD = 100.0


def detectable_difference(sd: float, n: int, level: float = LEVEL, power: float = POWER
                          ) -> float:
    """The smallest true paired difference that ``n`` seeds resolve (the interval of
    :func:`compare` excludes 0) with probability ``power``, for per-seed differences of
    standard deviation ``sd``: ``(t(level, n-1) + t_power(n-1)) * sd / sqrt(n)`` (the
    t-test's usual approximation). Infinite for ``n < 2``."""
    if not (math.isfinite(sd) and sd >= 0):
        raise ValueError(f"sd must be a finite number >= 0; got {sd!r}")
    if not 0.0 < power < 1.0:
        raise ValueError(f"power must be in (0, 1); got {power!r}")
    if n < 2:
        return math.inf
    from scipy import stats

    return (_t(level, n - 1) + float(stats.t.ppf(power, n - 1))) * sd / math.sqrt(n)


def seeds_to_detect(difference: float, sd: float, level: float = LEVEL, power: float = POWER,
                    max_seeds: int = 1000) -> int:
    """The fewest seeds (>= 2) whose :func:`detectable_difference` is at most ``difference``.

    Raises:
        ValueError: if ``difference`` is not > 0, or more than ``max_seeds`` would be needed.
    """
    if not (math.isfinite(difference) and difference > 0):
        raise ValueError(f"difference must be a finite number > 0; got {difference!r}")
    for n in range(2, max_seeds + 1):
        if detectable_difference(sd, n, level, power) <= difference:
            return n
    raise ValueError(f"resolving a difference of {difference:g} with a per-seed sd of {sd:g} "
                     f"needs more than {max_seeds} seeds")


def difference_sd(scores: Mapping[str, Mapping[int, float]], reference: str) -> tuple[float, int] | None:
    """The pooled sd of per-seed paired differences between each scheme and ``reference``
    (``scores``: scheme -> seed -> run score), and its degrees of freedom; ``None`` when no
    scheme shares two seeds with the reference."""
    ss, dof = 0.0, 0
    ref = scores.get(reference, {})
    for name, by_seed in scores.items():
        if name == reference:
            continue
        shared = sorted(set(by_seed) & set(ref))
        if len(shared) >= 2:
            d = np.array([by_seed[s] - ref[s] for s in shared])
            ss += float(((d - d.mean()) ** 2).sum())
            dof += len(d) - 1
    return None if dof == 0 else (math.sqrt(ss / dof), dof)
