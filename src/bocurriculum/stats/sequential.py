"""Adding paired seeds in rounds without spending the error rate twice.

A comparison that adds seeds until it is resolved and stops there looks at its data several
times; testing each look at 5% would reject a true null far more often than 5%. The rule
here is a **group-sequential test with alpha spending** (Lan & DeMets 1983): the looks come
after ``rounds[0] < rounds[1] < ...`` paired seeds, and the error spent by look ``k`` is at
most ``alpha * f(rounds[k] / rounds[-1])``, with the O'Brien-Fleming-type spending function
``f(t) = 2 - 2 Phi(z_{1-alpha/2} / sqrt(t)) / alpha`` (little error spent early, so the last
look keeps nearly the power of a single test at the cap) or the Pocock-type ``f(t) = ln(1 +
(e - 1) t)`` (more spent early: earlier stops for large effects, less power at the cap).

For the median estimand (the sign test, :mod:`bocurriculum.stats.paired`) the boundaries are exact:
under "no difference" the number of seeds the first scheme won is a binomial random walk, and
:func:`sign_boundaries` chooses at each look the widest rejection region whose probability of
a first crossing, computed by dynamic programming over that walk, keeps the cumulative error
within the spending. The rejection at look ``k`` is "at most ``b_k`` of the ``n_k`` seeds
went the other way"; its interval is the order-statistic interval ``[d_(b_k + 1), d_(n_k -
b_k)]``, a repeated confidence interval whose simultaneous coverage over the looks is at
least ``1 - alpha``. For the mean estimand (Student's t) :func:`t_boundaries` tests each
look at the error its round adds to the spending, a valid (conservative) rule by the union
bound. ``tests/stats/test_sequential.py`` measures both rules' size and power by simulation.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from bocurriculum.stats.paired import _check_estimand

ALPHA = 0.05
SPENDINGS = ("obrien-fleming", "pocock")


def _check_rounds(rounds: Sequence[int]) -> tuple[int, ...]:
    r = tuple(int(v) for v in rounds)
    if not r or any(v < 2 for v in r) or any(b <= a for a, b in itertools.pairwise(r)):
        raise ValueError(f"rounds must be increasing seed counts >= 2; got {list(rounds)}")
    return r


def spent(t: float, alpha: float = ALPHA, spending: str = "obrien-fleming") -> float:
    """The error spent by information fraction ``t`` in (0, 1]."""
    from scipy import stats

    if spending not in SPENDINGS:
        raise ValueError(f"spending must be one of {list(SPENDINGS)}; got {spending!r}")
    if not 0.0 < t <= 1.0:
        raise ValueError(f"t must be in (0, 1]; got {t!r}")
    if spending == "pocock":
        return alpha * math.log(1.0 + (math.e - 1.0) * t)
    return float(2.0 - 2.0 * stats.norm.cdf(stats.norm.ppf(1.0 - alpha / 2.0) / math.sqrt(t)))


def sign_boundaries(rounds: Sequence[int], alpha: float = ALPHA,
                    spending: str = "obrien-fleming") -> tuple[int, ...]:
    """``b_k`` for each look: reject at look ``k`` when at most ``b_k`` of its ``n_k`` paired
    differences lie on the other side of 0 (two-sided; ``-1``: no rejection possible at that
    look). Exact for continuous differences: the probability, under "no difference", of
    rejecting at any look is at most ``alpha`` (:func:`sign_error` computes it)."""
    from scipy import stats

    r = _check_rounds(rounds)
    total = r[-1]
    # alive[s]: probability of reaching this look with s wins and no rejection before
    alive = np.array([1.0])
    n_prev, used, out = 0, 0.0, []
    for n in r:
        step = stats.binom.pmf(np.arange(n - n_prev + 1), n - n_prev, 0.5)
        alive = np.convolve(alive, step)  # wins after n seeds
        budget = spent(n / total, alpha, spending)
        b = -1
        while b + 1 < (n + 1) // 2 and used + _tails(alive, n, b + 1) <= budget + 1e-15:
            b += 1  # widen the region while the error stays in budget
        used += _tails(alive, n, b)
        alive = _cut(alive, n, b)
        out.append(b)
        n_prev = n
    return tuple(out)


def _tails(alive: np.ndarray, n: int, b: int) -> float:
    """The probability in the rejection region "at most ``b`` of ``n`` on either side"."""
    return float(alive[: b + 1].sum() + alive[n - b:].sum()) if b >= 0 else 0.0


def _cut(alive: np.ndarray, n: int, b: int) -> np.ndarray:
    """``alive`` without the paths that rejected at this look."""
    if b < 0:
        return alive
    out = alive.copy()
    out[: b + 1] = 0.0
    out[n - b:] = 0.0
    return out


def sign_error(rounds: Sequence[int], bounds: Sequence[int]) -> float:
    """The exact probability, under "no difference", that the sign rule with ``bounds``
    rejects at some look."""
    from scipy import stats

    r = _check_rounds(rounds)
    alive, n_prev, total = np.array([1.0]), 0, 0.0
    for n, b in zip(r, bounds):
        alive = np.convolve(alive, stats.binom.pmf(np.arange(n - n_prev + 1), n - n_prev, 0.5))
        total += _tails(alive, n, b)
        alive = _cut(alive, n, b)
        n_prev = n
    return float(total)


def t_boundaries(rounds: Sequence[int], alpha: float = ALPHA,
                 spending: str = "obrien-fleming") -> tuple[float, ...]:
    """Critical |t| for each look of the mean's paired t test: look ``k`` tests at the error
    its round adds to the spending, ``alpha_k = f(t_k) - f(t_{k-1})`` (scaled by ``alpha``),
    as a two-sided Student's t test on its own seeds. By the union bound the error over all
    looks is at most ``alpha`` whatever the correlation of the looks (conservative: the
    looks' correlation, which exact normal-theory boundaries would use, is given away)."""
    from scipy import stats

    r = _check_rounds(rounds)
    out, before = [], 0.0
    for n in r:
        now = spent(n / r[-1], alpha, spending)
        out.append(float(stats.t.isf(max(now - before, 1e-300) / 2, n - 1)))
        before = now
    return tuple(out)


@dataclass(frozen=True)
class Look:
    """One round of a sequential comparison.

    Attributes:
        n: paired seeds at this look.
        estimate: the median (or mean) paired difference.
        low, high: the repeated confidence interval at this look.
        decision: ``"higher"``, ``"lower"`` or ``"continue"`` (``"not resolved"`` at the
            last look).
    """

    n: int
    estimate: float
    low: float
    high: float
    decision: str


@dataclass(frozen=True)
class SequentialResult:
    """The looks taken and why the comparison stopped."""

    looks: tuple[Look, ...]
    stopped: str
    """``"resolved"`` (a boundary was crossed), ``"cap"`` (the last round, not resolved) or
    ``"waiting"`` (fewer seeds than the next round needs)."""
    waiting_for: int | None = None
    """With ``stopped = "waiting"``: the seed count of the next look."""

    @property
    def verdict(self) -> str:
        last = self.looks[-1].decision if self.looks else "continue"
        return last if last in ("higher", "lower") else "not resolved"

    @property
    def next_round(self) -> int | None:
        """The seed count of the next look, or None when stopped."""
        return None if self.stopped != "waiting" else self.waiting_for


def sequential_compare(a: Mapping[int, float], b: Mapping[int, float], rounds: Sequence[int],
                       seed_order: Sequence[int] | None = None, alpha: float = ALPHA,
                       estimand: str = "median", spending: str = "obrien-fleming"
                       ) -> SequentialResult:
    """The group-sequential paired comparison of ``a - b`` on the seeds they share, taken in
    ``seed_order`` (default: ascending): look ``k`` uses the first ``rounds[k]`` shared seeds;
    it stops at the first look whose boundary is crossed, or at the last round.

    Looks need every earlier look's seeds: with fewer shared seeds than ``rounds[k]`` the
    result stops ``"waiting"`` with :attr:`SequentialResult.next_round` ``= rounds[k]``.
    """
    r = _check_rounds(rounds)
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha must be in (0, 1); got {alpha!r}")
    _check_estimand(estimand)
    shared = [s for s in (seed_order or sorted(set(a) & set(b))) if s in a and s in b]
    d_all = np.array([float(a[s]) - float(b[s]) for s in shared])
    bounds = _boundaries(r, alpha, spending, estimand)
    looks: list[Look] = []
    for k, n in enumerate(r):
        if d_all.size < n:
            return SequentialResult(tuple(looks), "waiting", n)
        d = d_all[:n]
        last = k == len(r) - 1
        if estimand == "median":
            bk = int(bounds[k])
            o = np.sort(d)
            est = float(np.median(d))
            lo, hi = (float(o[bk]), float(o[n - 1 - bk])) if bk >= 0 else (-math.inf, math.inf)
            higher = bk >= 0 and int(np.sum(d <= 0)) <= bk
            lower = bk >= 0 and int(np.sum(d >= 0)) <= bk
        else:
            est = float(d.mean())
            se = float(d.std(ddof=1)) / math.sqrt(n)
            half = float(bounds[k]) * se
            lo, hi = est - half, est + half
            higher, lower = lo > 0, hi < 0
            if se == 0:  # every seed the same: no t interval; the sign rule's boundary
                # says whether n seeds that all agree are enough (2 are not)
                bk = int(_boundaries(r, alpha, spending, "median")[k])
                higher, lower = bk >= 0 and est > 0, bk >= 0 and est < 0
        decision = "higher" if higher else "lower" if lower else (
            "not resolved" if last else "continue")
        looks.append(Look(n, est, lo, hi, decision))
        if higher or lower:
            return SequentialResult(tuple(looks), "resolved")
    return SequentialResult(tuple(looks), "cap")


@functools.lru_cache(maxsize=256)
def _boundaries(rounds: tuple[int, ...], alpha: float, spending: str, estimand: str
                ) -> tuple[float, ...]:
    if estimand == "median":
        return tuple(float(b) for b in sign_boundaries(rounds, alpha, spending))
    return t_boundaries(rounds, alpha, spending)


def rounds_between(first: int, cap: int) -> tuple[int, ...]:
    """Seed counts that double from ``first`` up to ``cap`` (the cap always the last)."""
    if first < 2 or cap < first:
        raise ValueError(f"need 2 <= first <= cap; got first={first}, cap={cap}")
    out = [first]
    while out[-1] * 2 < cap:
        out.append(out[-1] * 2)
    if out[-1] != cap:
        out.append(cap)
    return tuple(out)
