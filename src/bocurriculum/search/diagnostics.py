"""Did the search see a curriculum effect, and how large an effect could it have missed?

The search trains every told point on the same shared seeds (a point x seed design: each
trial runs ``search.seeds`` seeds, the same seeds for every trial). Under "no curriculum
effect" a run's value is a seed's offset plus noise, whatever the point. :func:`point_effect_test`
tests that with the F test of nested linear models, ``value = point + seed + noise`` against
``value = seed + noise`` (the two-way ANOVA of point x seed without interaction). With normal
noise of one variance the F test is exact for any design, balanced or not, as long as some
residual degree of freedom is left: the noise variance is estimated from the residuals and
that estimate's own uncertainty is in the F distribution. (The GP likelihood-ratio test it
replaces plugged the estimated noise in as if known and rejected 11-15% of no-effect datasets
at a nominal 5% at the quick design; tests/search/test_diagnostics.py measures this one's size,
power and bound by simulation.)

When the runs come with given noise variances (the seedless model told trial means) they are
weights, and with no residual degree of freedom the given variances are taken as known and
the test is the chi-square test of the same reduction in the weighted residual sum of
squares. With neither replicates nor given noise no test is possible (``method = "none"``).

What a "flat" result means. The test is blind to effects that are small against the noise at
this budget, so a flat result is reported with what the design could see:

- :meth:`SignalTest.power`: the chance the test rejects when the told points' true means have
  standard deviation ``effect_sd`` (the noncentral F or chi-square, exact for these fixed
  effects in a balanced design; in an unbalanced one the effects' spread is weighted by the
  design's effective replication, see ``replication``);
- :meth:`SignalTest.detectable_sd`: the effect sd detected with 80% power;
- :meth:`SignalTest.effect_upper`: a one-sided 95% upper bound on that sd from the data, by the
  modified large-sample method for a difference of expected mean squares (Graybill & Wang
  1980; Burdick & Graybill 1992): ``tau^2 = (E[MS_point] - E[MS_resid]) / r``. Its coverage is
  measured by simulation in the tests, not assumed.

So the report can say "no curriculum effect with an sd over the searched points larger than
X" instead of "no effect".
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import optimize, stats

LEVEL = 0.05
"""Significance level of the test for a curriculum effect."""
POWER = 0.8
"""The power :meth:`SignalTest.detectable_sd` solves for."""
CONFIDENCE = 0.95
"""One-sided confidence of :meth:`SignalTest.effect_upper`."""
METHODS = ("F", "chi2", "none")


@dataclass(frozen=True)
class SignalTest:
    """The test of "no curriculum effect" on the told runs.

    Attributes:
        method: ``"F"`` (noise estimated from the residuals; exact), ``"chi2"`` (given noise
            variances taken as known) or ``"none"`` (no degree of freedom to test with).
        statistic: the F (or chi-square) statistic; None for ``"none"``.
        df_effect: degrees of freedom of the point effects (distinct points minus 1, less any
            the seeds confound).
        df_resid: residual degrees of freedom (0 for ``"chi2"`` and ``"none"``).
        p_value: the test's p-value; None for ``"none"``.
        ms_effect, ms_resid: the mean squares (weighted units; ``ms_resid`` is 1 for
            ``"chi2"``: the given variances are the unit).
        replication: the design's effective runs per point, ``trace(Q) / df_effect`` with
            ``Q`` the point effects' quadratic form after the seeds (the seeds per point in a
            balanced design).
        level: the significance level ``flat`` uses.
    """

    method: str
    statistic: float | None
    df_effect: int
    df_resid: int
    p_value: float | None
    ms_effect: float
    ms_resid: float
    replication: float
    level: float = LEVEL

    @property
    def flat(self) -> bool | None:
        """``p_value >= level``: no curriculum effect detected; None when untested."""
        return None if self.p_value is None else bool(self.p_value >= self.level)

    @property
    def effect_sd(self) -> float:
        """The moment estimate of the sd of the told points' true means, ``>= 0``."""
        if self.method == "none" or self.replication <= 0:
            return math.nan
        return math.sqrt(max(self.ms_effect - self.ms_resid, 0.0) / self.replication)

    def _noncentrality(self, effect_sd: float) -> float:
        return self.replication * self.df_effect * effect_sd**2 / self.ms_resid

    def power(self, effect_sd: float) -> float:
        """The chance of rejecting at ``level`` when the told points' true means have sd
        ``effect_sd`` (the noise taken at its measured value). NaN when untested."""
        if not (math.isfinite(effect_sd) and effect_sd >= 0):
            raise ValueError(f"effect_sd must be a finite number >= 0; got {effect_sd!r}")
        if self.method == "none" or not math.isfinite(self.ms_resid):
            return math.nan
        if self.ms_resid <= 0:  # noise-free runs: any effect shows
            return 1.0 if effect_sd > 0 else self.level
        nc = self._noncentrality(effect_sd)
        if self.method == "F":
            crit = stats.f.isf(self.level, self.df_effect, self.df_resid)
            return float(stats.ncf.sf(crit, self.df_effect, self.df_resid, nc)) if nc > 0 \
                else self.level
        crit = stats.chi2.isf(self.level, self.df_effect)
        return float(stats.ncx2.sf(crit, self.df_effect, nc)) if nc > 0 else self.level

    def detectable_sd(self, power: float = POWER) -> float:
        """The effect sd the test detects with probability ``power``. NaN when untested."""
        if not self.level < power < 1.0:
            raise ValueError(f"power must be in (level={self.level}, 1); got {power!r}")
        if self.method == "none" or not math.isfinite(self.ms_resid) or self.replication <= 0:
            return math.nan
        if self.ms_resid <= 0:  # noise-free runs: any effect shows
            return 0.0
        hi = math.sqrt(self.ms_resid / self.replication)
        while self.power(hi) < power:
            hi *= 2.0
        return float(optimize.brentq(lambda s: self.power(s) - power, 0.0, hi, xtol=1e-9 * hi))

    def effect_upper(self, confidence: float = CONFIDENCE) -> float:
        """One-sided ``confidence`` upper bound on the sd of the told points' true means
        (modified large-sample method; see the module docstring). NaN when untested."""
        if not 0.5 < confidence < 1.0:
            raise ValueError(f"confidence must be in (0.5, 1); got {confidence!r}")
        if self.method == "none" or self.replication <= 0:
            return math.nan
        alpha = 1.0 - confidence
        h1 = self.df_effect / stats.chi2.ppf(alpha, self.df_effect) - 1.0
        ms1, ms2 = self.ms_effect, self.ms_resid
        if self.method == "F":
            g2 = 1.0 - self.df_resid / stats.chi2.isf(alpha, self.df_resid)
            spread = math.sqrt((h1 * ms1) ** 2 + (g2 * ms2) ** 2)
        else:  # the unit variance is known: only the effect's mean square is uncertain
            spread = h1 * ms1
        return math.sqrt(max(ms1 - ms2 + spread, 0.0) / self.replication)


def _one_hot(labels: Sequence[Hashable | None]) -> np.ndarray:
    ids = {g: i for i, g in enumerate(dict.fromkeys(v for v in labels if v is not None))}
    out = np.zeros((len(labels), len(ids)))
    for row, v in enumerate(labels):
        if v is not None:
            out[row, ids[v]] = 1.0
    return out


def _projector(A: np.ndarray) -> tuple[np.ndarray, int]:
    """The orthogonal projector onto the column space of ``A``, and its rank."""
    if A.shape[1] == 0:
        return np.zeros((A.shape[0], A.shape[0])), 0
    u, s, _ = np.linalg.svd(A, full_matrices=False)
    rank = int(np.sum(s > s.max() * max(A.shape) * np.finfo(float).eps))
    u = u[:, :rank]
    return u @ u.T, rank


def point_effect_test(points: Sequence[Hashable], seeds: Sequence[Hashable | None],
                      values: Sequence[float], noise_var: Sequence[float] | None = None,
                      level: float = LEVEL) -> SignalTest:
    """Tests "no curriculum effect": ``value = seed + noise`` against ``value = point + seed
    + noise`` (see the module docstring).

    Args:
        points: one hashable key per run (e.g. the point as a tuple of ints).
        seeds: the run's training seed, or None (a run without a seed gets no offset).
        values: the runs' values.
        noise_var: optional per-run noise variances (weights ``1 / noise_var``; taken as known
            where no residual degree of freedom is left).
        level: the significance level of ``flat``.

    Raises:
        ValueError: on mismatched lengths, non-finite values or non-positive variances.
    """
    y = np.asarray(values, dtype=float)
    n = y.size
    if len(points) != n or len(seeds) != n:
        raise ValueError(f"points, seeds and values must have one entry per run; got "
                         f"{len(points)}, {len(seeds)} and {n}")
    if not np.all(np.isfinite(y)):
        raise ValueError("values must be finite")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1); got {level!r}")
    known = noise_var is not None
    w = np.ones(n)
    if known:
        v = np.asarray(noise_var, dtype=float)
        if v.shape != (n,) or not np.all(np.isfinite(v)) or np.any(v <= 0):
            raise ValueError("noise_var must be one finite variance > 0 per run")
        w = 1.0 / v
    sw = np.sqrt(w)[:, None]
    P = _one_hot(list(points))
    S = _one_hot(list(seeds))
    H_red, r_red = _projector(sw * np.column_stack([np.ones(n), S]))
    H_full, r_full = _projector(sw * np.column_stack([P, S]))
    yw = np.sqrt(w) * y
    df1, df2 = r_full - r_red, n - r_full
    D = H_full - H_red
    ss_effect = float(yw @ D @ yw)
    ss_resid = float(yw @ yw - yw @ H_full @ yw)
    Pw = sw * P
    replication = float(np.trace(Pw.T @ D @ Pw)) / df1 if df1 > 0 else 0.0
    if df1 <= 0:
        return SignalTest("none", None, 0, max(df2, 0), None, math.nan, math.nan, 0.0, level)
    ms1 = max(ss_effect, 0.0) / df1
    if df2 > 0:
        ms2 = max(ss_resid, 0.0) / df2
        if ms2 <= 0:  # an exact fit: any point difference is beyond noise
            stat, p = math.inf, (0.0 if ms1 > 0 else 1.0)
        else:
            stat = ms1 / ms2
            p = float(stats.f.sf(stat, df1, df2))
        return SignalTest("F", stat, df1, df2, p, ms1, ms2, replication, level)
    if known:
        stat = ms1 * df1
        return SignalTest("chi2", stat, df1, 0, float(stats.chi2.sf(stat, df1)), ms1, 1.0,
                          replication, level)
    return SignalTest("none", None, df1, 0, None, ms1, math.nan, replication, level)


def hyperparameters_at_bound(kernel: Any, tolerance: float) -> list[str]:
    """The fitted hyperparameters of a scikit-learn kernel within ``tolerance`` (in log) of a
    bound, as ``"name=lower"`` / ``"name=upper"``; a vector hyperparameter (e.g. one length
    scale per coordinate) is checked element by element, as ``"name[i]=..."``."""
    out = []
    theta = np.asarray(kernel.theta, dtype=float)
    i = 0
    for h in kernel.hyperparameters:
        if h.fixed:
            continue
        bounds = np.log(np.asarray(h.bounds, dtype=float)).reshape(-1, 2)
        name = h.name.replace("kernel__", "").replace("k1__", "").replace("k2__", "")
        for j in range(h.n_elements):
            lo, hi = bounds[j if len(bounds) > 1 else 0]
            label = f"{name}[{j}]" if h.n_elements > 1 else name
            if theta[i + j] - lo < tolerance:
                out.append(f"{label}=lower")
            elif hi - theta[i + j] < tolerance:
                out.append(f"{label}=upper")
        i += h.n_elements
    return out
