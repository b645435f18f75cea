"""The surrogate model: a Gaussian process fitted to the told values, and the noise they carry.

scikit-learn's :class:`~sklearn.gaussian_process.GaussianProcessRegressor` with
``C * Matern(nu=5/2)`` (on the point columns when values carry seed labels, plus a per-seed
offset) and a measured per-sample noise variance (:func:`fit_gp`); the noise measured from
replicates, pooled within points (:func:`pooled_variance`) or net of seed offsets
(:func:`additive_residual_variance`); and the kriging believer's conditioning on fantasies
(:func:`condition`). :mod:`bocurriculum.search.optimizer` says when each is used.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel

from bocurriculum.search.kernels import NO_SEED, OnColumns, SeedOffset, find

_OUTPUT_SCALE_BOUNDS = (1e-4, 1e4)  # for C, in units of y_scale**2
_LENGTH_SCALE_RANGE = 100.0  # fitted length scales may move this factor either way
JITTER = 1e-10  # added to the kernel diagonal for a stable Cholesky factor
_SEED_VARIANCE_BOUNDS = (1e-6, 1e4)  # for a seed offset's variance, units of y_scale**2


@dataclass(eq=False)
class GPModel:
    """A fitted GP, the prior mean its targets were centred on and the constant they were
    divided by; ``alpha`` is its per-sample diagonal (noise variance + jitter, scaled)."""

    gp: GaussianProcessRegressor
    scale: float
    offset: float
    alpha: np.ndarray
    seeded: bool = False
    noise: float = field(init=False)

    def __post_init__(self) -> None:
        white = find(self.gp.kernel_, WhiteKernel)
        self.noise = 0.0 if white is None else float(white.noise_level)  # type: ignore[attr-defined]

    def inputs(self, X: np.ndarray) -> np.ndarray:
        """``X`` as the GP's inputs: with the "no seed" label column when seeded."""
        return np.column_stack([X, np.full(len(X), NO_SEED)]) if self.seeded else X

    def predict(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Latent posterior mean and std (no seed offset, no observation noise), in units of
        ``(y - offset) / scale``."""
        mean, std = self.gp.predict(self.inputs(X), return_std=True)
        # sklearn's std includes a White kernel's observation noise (not the per-sample
        # alpha); UCB wants the latent f.
        return mean, np.sqrt(np.maximum(std**2 - self.noise, 0.0))


def fit_gp(cfg: Any, design: np.ndarray, values: Sequence[float],
           noise: Sequence[float | None], seeded: bool,
           replicate_variance: Callable[[], float | None]
           ) -> tuple[GPModel, str, list[str]]:
    """The GP of ``cfg`` (a :class:`bocurriculum.search.optimizer.BOConfig`) fitted to
    ``values`` at ``design`` (the points, with a seed-label column when ``seeded``).

    Each value's noise variance is ``noise`` where given; where not, the variance measured
    from replicates (``replicate_variance()``, called only then) for all, or, without
    replicates, a White-noise term fitted by marginal likelihood. Returns the model, which
    of the three gave the noise (``given``, ``replicates``, ``fitted``) and the fit's
    convergence warnings (a hyperparameter at a bound)."""
    y = np.asarray(values)
    offset = float(np.mean(y)) if cfg.prior_mean == "mean" else 0.0
    yc = y - offset
    scale = cfg.y_scale if cfg.y_scale is not None else float(np.max(np.abs(yc))) or 1.0
    ls = np.asarray(cfg.length_scales)
    ls_bounds: Any = (
        np.column_stack([ls / _LENGTH_SCALE_RANGE, ls * _LENGTH_SCALE_RANGE])
        if cfg.fit_length_scales
        else "fixed"
    )
    given = np.array([np.nan if v is None else v for v in noise], dtype=float)
    missing = np.isnan(given)
    source = "given"
    if missing.any():
        pooled = replicate_variance()
        if pooled is not None:
            given[missing] = pooled
            missing[:] = False
            source = "replicates"
        else:
            source = "fitted"
    alpha = np.where(missing, 0.0, given) / scale**2 + JITTER
    matern = Matern(length_scale=ls, length_scale_bounds=ls_bounds, nu=2.5)
    kernel: Any = ConstantKernel(1.0, _OUTPUT_SCALE_BOUNDS) * (
        OnColumns(matern, cfg.dim) if seeded else matern)
    if seeded:
        kernel = kernel + SeedOffset(0.1, _SEED_VARIANCE_BOUNDS)
    if source == "fitted":
        kernel = kernel + WhiteKernel(cfg.noise, cfg.noise_bounds)
    gp = GaussianProcessRegressor(
        kernel=kernel,
        alpha=alpha,
        normalize_y=False,
        n_restarts_optimizer=cfg.gp_restarts,
        random_state=cfg.seed,
    )
    with warnings.catch_warnings(record=True) as caught:
        # Hitting a bound (e.g. the noise floor on a noise-free objective, or the output
        # scale's floor on a flat one) is expected; it is not hidden but reported, by
        # diagnostics() (its "at_bound" and "warnings").
        warnings.simplefilter("always", ConvergenceWarning)
        gp.fit(design, yc / scale)
    warned = sorted({str(w.message) for w in caught
                                 if issubclass(w.category, ConvergenceWarning)})
    return GPModel(gp, scale, offset, alpha, seeded), source, warned


def condition(base: GPModel, design: np.ndarray, fantasies: list[np.ndarray]) -> GPModel:
    """``base`` (fitted at ``design``) conditioned on ``fantasies`` at its posterior mean,
    hyperparameters kept: the kriging believer of a batch."""
    F = np.asarray(fantasies, dtype=float)
    alpha = np.concatenate([base.alpha, np.full(len(F), JITTER)])
    gp = GaussianProcessRegressor(
        kernel=base.gp.kernel_, alpha=alpha, normalize_y=False, optimizer=None
    )
    gp.fit(np.vstack([design, base.inputs(F)]),
           np.concatenate([base.gp.y_train_, base.gp.predict(base.inputs(F))]))
    return GPModel(gp, base.scale, base.offset, alpha, base.seeded)


def pooled_variance(groups: Iterable[Sequence[float]]) -> float | None:
    """The pooled within-group variance ``sum_g sum_i (y_gi - mean_g)^2 / sum_g (n_g - 1)``
    of groups of repeated measurements; ``None`` when no group has two values."""
    ss, dof = 0.0, 0
    for g in groups:
        if len(g) > 1:
            m = math.fsum(g) / len(g)
            ss += math.fsum((v - m) ** 2 for v in g)
            dof += len(g) - 1
    return ss / dof if dof else None


def additive_residual_variance(groups: Sequence[Any], seeds: Sequence[int | None],
                               values: Sequence[float]) -> float | None:
    """The noise variance net of seed offsets: the residual mean square of the least-squares
    fit ``value = a_group + b_seed`` (observations without a seed get no ``b``), over
    ``n - rank`` degrees of freedom; ``None`` when no degree of freedom is left (e.g. every
    group told once). Works for any unbalanced design."""
    n = len(values)
    if n == 0:
        return None
    gids = {g: i for i, g in enumerate(dict.fromkeys(groups))}
    sids = {s: i for i, s in enumerate(dict.fromkeys(s for s in seeds if s is not None))}
    A = np.zeros((n, len(gids) + len(sids)))
    for row, (g, s) in enumerate(zip(groups, seeds)):
        A[row, gids[g]] = 1.0
        if s is not None:
            A[row, len(gids) + sids[s]] = 1.0
    y = np.asarray(values, dtype=float)
    coef, _, rank, _ = np.linalg.lstsq(A, y, rcond=None)
    dof = n - int(rank)
    if dof <= 0:
        return None
    resid = y - A @ coef
    return float(resid @ resid) / dof
