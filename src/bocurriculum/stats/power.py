"""Planning seeds: the power of :func:`~bocurriculum.stats.paired.compare` to resolve a
paired difference, the smallest difference a number of seeds resolves, the seeds a
difference needs (and their range over the uncertainty of a measured sd), and the pooled sd of
per-seed differences measured in an output directory.

Everything is exact for normal per-seed differences: the noncentral t for the mean estimand,
the binomial of the sign test's interval for the median (:mod:`bocurriculum.stats.paired`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from bocurriculum.stats.paired import LEVEL, MIN_COVERAGE, _check_estimand, _t, sign_interval_index

POWER = 0.8
#: The sd of one seed's paired difference between two schemes that planning assumes when the
#: output directory has no runs to measure it from (``study.detect_sd``). Measured on state
#: observations: about 50 at the gate's 1000 episodes (PPO-Default - manual, 10 seeds) and
#: about 120 at the quick budget's 400 (BO - PPO-Default, 5 seeds); docs/results.md.
DEFAULT_DIFFERENCE_SD = 100.0


def resolving_power(difference: float, sd: float, n: int, level: float = LEVEL,
                    estimand: str = "median") -> float:
    """The chance that :func:`compare` resolves (two-sided) a true paired difference
    ``difference`` from ``n`` seeds whose differences are normal with sd ``sd``: exact, by
    the noncentral t for the mean, by the binomial of the sign test's interval for the
    median (``P(d > 0) = Phi(difference / sd)``). 0 where ``n`` seeds give no verdict."""
    from scipy import stats

    _check_estimand(estimand)
    if n < 2:
        return 0.0
    if sd == 0:
        return 1.0 if difference != 0 else 0.0
    if estimand == "mean":
        crit = _t(level, n - 1)
        nc = difference / sd * math.sqrt(n)
        # the far tail through the symmetry cdf(-c; nc) = sf(c; -nc): scipy's cdf there
        # can be NaN at large nc
        far = float(stats.nct.sf(crit, n - 1, -abs(nc)))
        return float(stats.nct.sf(crit, n - 1, abs(nc))) + (far if math.isfinite(far) else 0.0)
    j, coverage = sign_interval_index(n, level)
    if coverage < MIN_COVERAGE:
        return 0.0
    q = float(stats.norm.cdf(difference / sd))
    # the interval lies above 0 when at most j - 1 differences are <= 0, below when at most
    # j - 1 are >= 0
    return float(stats.binom.cdf(j - 1, n, 1 - q) + stats.binom.cdf(j - 1, n, q))


def detectable_difference(sd: float, n: int, level: float = LEVEL, power: float = POWER,
                          estimand: str = "median") -> float:
    """The smallest true paired difference that ``n`` seeds resolve with probability
    ``power`` (the interval of :func:`compare` excludes 0), for normal per-seed differences
    of standard deviation ``sd``: solved from the exact :func:`resolving_power` (noncentral t for the
    mean; the sign test's binomial for the median). Infinite where ``n`` seeds cannot reach
    that power at any difference (``n < 2``; for the median ``n < 5``, or a power above what
    the sign interval's discreteness allows)."""
    from scipy import optimize

    if not (math.isfinite(sd) and sd >= 0):
        raise ValueError(f"sd must be a finite number >= 0; got {sd!r}")
    if not 0.0 < power < 1.0:
        raise ValueError(f"power must be in (0, 1); got {power!r}")
    if n < 2:
        return math.inf
    if sd == 0:
        return 0.0
    hi = sd
    while resolving_power(hi, sd, n, level, estimand) < power:
        hi *= 2.0
        if hi > 1e3 * sd:
            return math.inf
    return float(optimize.brentq(lambda x: resolving_power(x, sd, n, level, estimand) - power,
                                 0.0, hi, xtol=1e-10 * sd))


def seeds_to_detect(difference: float, sd: float, level: float = LEVEL, power: float = POWER,
                    max_seeds: int = 1000, estimand: str = "median") -> int:
    """The fewest seeds (>= 2) that resolve ``difference`` with probability ``power``
    (exact :func:`resolving_power`, normal per-seed differences of sd ``sd``).

    Raises:
        ValueError: if ``difference`` is not > 0, or more than ``max_seeds`` would be needed.
    """
    if not (math.isfinite(difference) and difference > 0):
        raise ValueError(f"difference must be a finite number > 0; got {difference!r}")
    for n in range(2, max_seeds + 1):
        if resolving_power(difference, sd, n, level, estimand) >= power:
            return n
    raise ValueError(f"resolving a difference of {difference:g} with a per-seed sd of {sd:g} "
                     f"needs more than {max_seeds} seeds")


def sd_interval(sd: float, dof: int, level: float = LEVEL) -> tuple[float, float]:
    """The ``level`` chi-square interval of a normal sd estimated as ``sd`` on ``dof``
    degrees of freedom."""
    from scipy import stats

    if dof < 1:
        return 0.0, math.inf
    a = (1 - level) / 2
    return (sd * math.sqrt(dof / stats.chi2.ppf(1 - a, dof)),
            sd * math.sqrt(dof / stats.chi2.ppf(a, dof)))


def seeds_range(difference: float, sd: float, dof: int, level: float = LEVEL,
                power: float = POWER, estimand: str = "median", max_seeds: int = 1000
                ) -> tuple[int, int | None]:
    """The seeds needed to resolve ``difference`` at the ends of the sd's own ``level``
    interval (:func:`sd_interval`): ``(fewest, most)``, ``most`` None when the upper sd
    would need more than ``max_seeds`` (or is unbounded)."""
    lo, hi = sd_interval(sd, dof, level)
    few = seeds_to_detect(difference, lo, level, power, max_seeds, estimand) if lo > 0 else 2
    try:
        many = (seeds_to_detect(difference, hi, level, power, max_seeds, estimand)
                if math.isfinite(hi) else None)
    except ValueError:
        many = None
    return few, many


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
