"""Gaussian-process Bayesian optimisation with UCB over strictly increasing integer vectors.

The model is scikit-learn's :class:`~sklearn.gaussian_process.GaussianProcessRegressor` with

``k(x, x') = C * Matern(x, x'; length_scales, nu=5/2)``

plus a *measured* observation noise. The output scale ``C`` is fitted by maximum marginal
likelihood at every ``tell``; the length scales (in the units of the inputs, e.g. episodes) are
held fixed unless ``fit_length_scales=True``.

Noise. A noisy RL objective (one training seed of a curriculum scores 395-690 at the quick
budget) must not be modelled as exact. Each observation carries a noise variance, used as a
fixed per-sample term on the kernel diagonal (scikit-learn's per-sample ``alpha``), never
fitted:

- ``tell(x, y, noise_var=v)`` gives it (e.g. a trial mean over ``k`` seeds: the pooled
  within-trial variance divided by ``k``);
- without ``noise_var``, repeated points (replicates) give it: the pooled within-point
  variance over all replicated points is the noise variance of every single observation;
- only with neither is a White-noise term fitted by marginal likelihood within
  ``noise_bounds``. That fit can collapse to its lower bound on few points (it did on the
  first quick study), so the study never relies on it. :attr:`CurriculumBO.noise_source`
  says which of the three is in use.

Prior mean. ``prior_mean="mean"`` (the default) is a constant equal to the mean of the told
values; ``"zero"`` is the paper's ``mu_0 = 0`` (the ``paper`` preset keeps it). The choice
matters away from the data: the posterior mean reverts to the prior one or two length scales
from the nearest observation. With a zero prior and returns of several hundred, unexplored
regions look *worse* than any observed point, so UCB there is driven by ``lambda * sigma``
alone and the search stays close to the data unless ``lambda`` is large; with the mean prior
unexplored regions look average, and UCB explores wherever ``sigma`` is high.

Targets are centred on the prior mean and divided by a positive constant ``y_scale`` (by
default the largest ``|y - prior|`` told so far) before fitting. This is a pure change of
units: the fitted model, and so every posterior and UCB value reported here (always in the
units of ``y``), is the same for any positive scale. It keeps the output scale near 1,
inside the hyperparameter bounds, whatever the range of the objective.

The acquisition is UCB, ``mu(x) + lambda * sigma(x)`` with ``sigma`` the posterior standard
deviation of the latent function (observation noise excluded). Note ``lambda`` multiplies the
standard deviation; BoTorch's ``UpperConfidenceBound(beta)`` uses ``sqrt(beta)``, so the
default ``lambda = 1.9`` is ``beta = 3.61`` there.
"""

from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import minimize
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel
from threadpoolctl import threadpool_limits

from bocurriculum.search.diagnostics import hyperparameters_at_bound, point_effect_test
from bocurriculum.search.kernels import NO_SEED, OnColumns, SeedOffset, find
from bocurriculum.search.space import (
    Point,
    is_integer,
    to_feasible,
    validate_bounds,
    validate_point,
)

_OUTPUT_SCALE_BOUNDS = (1e-4, 1e4)  # for C, in units of y_scale**2
_LENGTH_SCALE_RANGE = 100.0  # fitted length scales may move this factor either way
_JITTER = 1e-10  # added to the kernel diagonal for a stable Cholesky factor
_FD_STEP = 1e-4  # central-difference step for the UCB gradient, in unit-box coordinates
_NEIGHBOURHOOD_MAX = 20_000  # integer points scored around the continuous optimum at once
_SEED_VARIANCE_BOUNDS = (1e-6, 1e4)  # for a seed offset's variance, units of y_scale**2
_AT_BOUND = 0.01  # a fitted log-hyperparameter this close to a bound counts as at it
FLAT_LEVEL = 0.05  # significance level of the test for a curriculum effect
PRIOR_MEANS = ("mean", "zero")
NOISE_SOURCES = ("given", "replicates", "fitted")



@dataclass(frozen=True)
class BOConfig:
    """Validated settings of :class:`CurriculumBO`; serialisable with :meth:`to_dict`.

    Attributes:
        bounds: ``d`` pairs ``(lower, upper)`` of integers, one per coordinate.
        length_scales: Matern length scale per coordinate, in input units (> 0).
        ucb_lambda: UCB exploration weight on the posterior standard deviation (>= 0).
        seed: seed of all randomness in ``ask`` and in the GP fit (>= 0).
        fit_length_scales: fit the length scales by marginal likelihood (from the given
            values, within a factor 100 either way) instead of holding them fixed.
        n_restarts: random starting points of the L-BFGS-B UCB maximisation (>= 1).
        n_candidates: random points scored before the local searches; the best one is also
            used as a starting point (>= 1).
        noise: initial White-kernel noise variance, in units of ``y_scale**2`` (> 0).
        noise_bounds: bounds of the fitted noise variance, in units of ``y_scale**2``.
        y_scale: fixed positive divisor of the targets, or ``None`` for the largest ``|y|``
            told so far (see the module docstring: a change of units only).
        gp_restarts: extra random restarts of the GP hyperparameter fit (>= 0).
        prior_mean: ``"mean"`` (constant = mean of the told values) or ``"zero"`` (the
            paper's).
        seed_model: how a search tells this optimiser its trials
            (:func:`bocurriculum.search.fit_optimizer`): one value per training seed with
            its seed label, so the model has per-seed offsets (``True``), or each trial's
            mean with its noise (``False``, the paper's model). The optimiser itself takes
            whatever it is told.
    """

    bounds: tuple[tuple[int, int], ...]
    length_scales: tuple[float, ...]
    ucb_lambda: float = 1.9
    seed: int = 0
    fit_length_scales: bool = False
    n_restarts: int = 30
    n_candidates: int = 2000
    noise: float = 1e-3
    noise_bounds: tuple[float, float] = (1e-6, 1e-1)
    y_scale: float | None = None
    gp_restarts: int = 2
    prior_mean: str = "mean"
    seed_model: bool = True

    def __post_init__(self) -> None:
        if self.prior_mean not in PRIOR_MEANS:
            raise ValueError(
                f"prior_mean must be one of {PRIOR_MEANS}; got {self.prior_mean!r}"
            )
        box = validate_bounds(self.bounds)
        object.__setattr__(self, "bounds", tuple((int(lo), int(hi)) for lo, hi in box))
        try:
            ls = np.asarray(self.length_scales, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(
                f"length_scales must be a sequence of numbers; got {self.length_scales!r}"
            ) from None
        if ls.shape != (len(box),) or not np.all(np.isfinite(ls)) or np.any(ls <= 0):
            raise ValueError(
                f"length_scales must be {len(box)} finite positive numbers (one per dimension "
                f"of bounds); got {self.length_scales!r}"
            )
        object.__setattr__(self, "length_scales", tuple(float(v) for v in ls))
        lam = self.ucb_lambda
        if isinstance(lam, bool) or not isinstance(lam, (int, float)) or not math.isfinite(lam):
            raise ValueError(f"ucb_lambda must be a finite number >= 0; got {lam!r}")
        if lam < 0:
            raise ValueError(f"ucb_lambda must be >= 0 (0 is pure exploitation); got {lam!r}")
        object.__setattr__(self, "ucb_lambda", float(lam))
        if self.fit_length_scales not in (True, False):
            raise ValueError(
                f"fit_length_scales must be True or False; got {self.fit_length_scales!r}"
            )
        object.__setattr__(self, "fit_length_scales", bool(self.fit_length_scales))
        if self.seed_model not in (True, False):
            raise ValueError(f"seed_model must be True or False; got {self.seed_model!r}")
        object.__setattr__(self, "seed_model", bool(self.seed_model))
        for name, minimum in (("seed", 0), ("n_restarts", 1), ("n_candidates", 1),
                              ("gp_restarts", 0)):
            value = getattr(self, name)
            if not is_integer(value) or value < minimum:
                raise ValueError(f"{name} must be an integer >= {minimum}; got {value!r}")
            object.__setattr__(self, name, int(value))
        nb = tuple(self.noise_bounds)
        if len(nb) != 2 or not all(
            isinstance(v, (int, float)) and math.isfinite(v) and v > 0 for v in nb
        ) or not nb[0] < nb[1]:
            raise ValueError(
                f"noise_bounds must be two finite numbers 0 < low < high; got {self.noise_bounds!r}"
            )
        object.__setattr__(self, "noise_bounds", (float(nb[0]), float(nb[1])))
        if not (isinstance(self.noise, (int, float)) and nb[0] <= self.noise <= nb[1]):
            raise ValueError(
                f"noise must be a number inside noise_bounds {nb}; got {self.noise!r}"
            )
        object.__setattr__(self, "noise", float(self.noise))
        ys = self.y_scale
        if ys is not None and not (
            isinstance(ys, (int, float)) and not isinstance(ys, bool) and math.isfinite(ys)
            and ys > 0
        ):
            raise ValueError(f"y_scale must be None or a finite number > 0; got {ys!r}")

    @property
    def dim(self) -> int:
        """Number of coordinates ``d``."""
        return len(self.bounds)

    def to_dict(self) -> dict[str, Any]:
        """The settings as JSON-compatible builtins (tuples become lists)."""
        out = asdict(self)
        out["bounds"] = [list(b) for b in self.bounds]
        out["length_scales"] = list(self.length_scales)
        out["noise_bounds"] = list(self.noise_bounds)
        return out


@dataclass(eq=False)
class _Model:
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


class CurriculumBO:
    """Ask/tell Bayesian optimiser of a noisy score over strictly increasing integer vectors.

    It maximises. Points are lists of ``d`` ints with ``x[0] < ... < x[d-1]`` inside the
    bounds; it knows nothing of what they mean.

    ``ask`` is deterministic given the seed, the observations and the pending points (its
    random generator is seeded from them), so an optimiser rebuilt from a journal asks the
    same points as the one that wrote it.

    Batches use the *kriging believer*: the ``k``-th point of a batch maximises UCB under the
    GP conditioned, with its hyperparameters kept, on the observations plus the pending
    points and the first ``k - 1`` batch points, each given its posterior mean as a fantasy
    value. Fantasies at the mean leave the posterior mean unchanged and shrink the standard
    deviation around them, so the batch spreads out without a refit.

    Args:
        bounds: ``d`` pairs ``(lower, upper)`` of integers, e.g.
            ``[[150, 250], [330, 450], [730, 830]]``.
        length_scales: Matern length scale per coordinate, in input units, e.g.
            ``[19.9, 26.5, 21.15]``.
        ucb_lambda: weight of the posterior std in UCB (the paper's 1.9).
        seed: seed of all randomness.
        fit_length_scales: fit the length scales instead of holding them fixed.
        n_restarts: random starts of the L-BFGS-B maximisation of UCB.
        n_candidates: random points scored to seed that maximisation.
        noise: initial noise variance in units of ``y_scale**2``; fitted within
            ``noise_bounds``.
        noise_bounds: bounds of the fitted noise variance.
        y_scale: positive divisor of the targets, or ``None`` for the largest ``|y|``.
        gp_restarts: extra random restarts of the GP hyperparameter fit.
        prior_mean: ``"mean"`` or ``"zero"`` (see the module docstring).
        seed_model: a search tells it per-seed values with seed labels (see
            :class:`BOConfig`).

    Raises:
        ValueError: on invalid settings (see :class:`BOConfig`).
    """

    def __init__(
        self,
        bounds: Sequence[Sequence[int]],
        length_scales: Sequence[float],
        ucb_lambda: float = 1.9,
        seed: int = 0,
        fit_length_scales: bool = False,
        n_restarts: int = 30,
        n_candidates: int = 2000,
        noise: float = 1e-3,
        noise_bounds: tuple[float, float] = (1e-6, 1e-1),
        y_scale: float | None = None,
        gp_restarts: int = 2,
        prior_mean: str = "mean",
        seed_model: bool = True,
    ) -> None:
        self.config = BOConfig(
            bounds=bounds,  # type: ignore[arg-type]  # normalised by BOConfig
            length_scales=length_scales,  # type: ignore[arg-type]
            ucb_lambda=ucb_lambda,
            seed=seed,
            fit_length_scales=fit_length_scales,
            n_restarts=n_restarts,
            n_candidates=n_candidates,
            noise=noise,
            noise_bounds=noise_bounds,
            y_scale=y_scale,
            gp_restarts=gp_restarts,
            prior_mean=prior_mean,
            seed_model=seed_model,
        )
        self._box = np.asarray(self.config.bounds, dtype=np.int64)
        self._X: list[np.ndarray] = []
        self._y: list[float] = []
        self._noise: list[float | None] = []
        self._seeds: list[int | None] = []
        self._model: _Model | None = None
        self._fit_warnings: list[str] = []

    @classmethod
    def from_config(cls, config: BOConfig) -> CurriculumBO:
        """Builds an optimiser from a :class:`BOConfig`."""
        return cls(**asdict(config))

    # ------------------------------------------------------------------ data

    @property
    def bounds(self) -> np.ndarray:
        """The box, integer array of shape ``(d, 2)``."""
        return self._box.copy()

    @property
    def n_observations(self) -> int:
        """Number of ``(x, y)`` pairs told so far."""
        return len(self._y)

    @property
    def X(self) -> np.ndarray:
        """Observed points, shape ``(n, d)``."""
        return np.array(self._X, dtype=float).reshape(-1, self.config.dim)

    @property
    def y(self) -> np.ndarray:
        """Observed values, shape ``(n,)``."""
        return np.array(self._y, dtype=float)

    @property
    def seeds(self) -> list[int | None]:
        """The seed label of each observation (``None``: told without one)."""
        return list(self._seeds)

    @property
    def length_scales(self) -> np.ndarray:
        """Length scales in use: the fitted ones after a fit, else the configured ones."""
        if self._model is None:
            return np.array(self.config.length_scales)
        matern = find(self._model.gp.kernel_, Matern)
        return np.atleast_1d(matern.length_scale).astype(float)  # type: ignore[union-attr]

    @property
    def kernel(self) -> Any:
        """The fitted scikit-learn kernel (``C * Matern``, plus ``White`` when the noise is
        fitted), or ``None`` before a fit."""
        return None if self._model is None else self._model.gp.kernel_

    @property
    def noise_var(self) -> np.ndarray:
        """Noise variance of each observation in use, in units of ``y**2``, shape ``(n,)``
        (the fitted White noise for all when :attr:`noise_source` is ``"fitted"``)."""
        if self._model is None:
            return np.zeros(0)
        return (self._model.alpha - _JITTER + self._model.noise) * self._model.scale**2

    @property
    def noise_source(self) -> str | None:
        """``"given"``, ``"replicates"`` or ``"fitted"`` (see the module docstring); ``None``
        before any observation."""
        return None if self._model is None else self._source

    def tell(
        self,
        x: Sequence[float] | Sequence[Sequence[float]],
        y: float | Sequence[float],
        noise_var: float | Sequence[float | None] | None = None,
        seed: int | Sequence[int | None] | None = None,
    ) -> None:
        """Adds observations and refits the GP hyperparameters (once per call).

        A point may be told more than once (replicates, e.g. one curriculum trained with
        several seeds); replicates measure the noise when ``noise_var`` is not given.

        Seed labels. Told with ``seed``, each value is one training seed's, and the model
        gains a per-seed offset shared by every point (see :mod:`bocurriculum.search.kernels`):
        a seed that helps one curriculum helps them all, so that offset is not noise and
        cancels between curricula. The noise is then measured net of the offsets (the
        residual variance of an additive point + seed model of the replicates), and the
        offsets' variance is fitted by marginal likelihood. Any mix of seeds works
        (unbalanced designs, seeds told once); observations told without a seed have no
        offset.

        Args:
            x: one point (``d`` numbers) or a batch (``m`` points; an empty batch is a no-op).
            y: its value (a number) or the batch's ``m`` values; finite.
            noise_var: the observation noise variance of the value(s), in units of ``y**2``
                (>= 0): one number for one point, a number or ``m`` numbers for a batch, or
                ``None`` to estimate it from replicates.
            seed: the training seed of the value(s) (an integer >= 0): one for one point,
                one or ``m`` for a batch (``None`` entries: no seed), or ``None``.

        Raises:
            ValueError: if a point has the wrong length, lies outside the bounds, or a value
                or noise variance is not finite (or negative), a seed is not an integer
                >= 0, or the batch sizes differ.
        """
        d = self.config.dim
        try:
            xs = np.asarray(x, dtype=float)
        except (TypeError, ValueError):
            xs = np.empty((0, 0, 0))
        if xs.size == 0 and xs.ndim == 1 and isinstance(y, Sequence) and len(y) == 0:
            return  # an empty batch
        if xs.ndim == 1 and xs.size:
            points = [validate_point(xs, self._box)]
            values: list[Any] = [y]
            noises: list[Any] = [noise_var]
            seeds: list[Any] = [seed]
        elif xs.ndim == 2:
            points = [validate_point(p, self._box, f"x[{i}]") for i, p in enumerate(xs)]
            values = list(y) if isinstance(y, (Sequence, np.ndarray)) else [y]
            if len(values) != len(points):
                raise ValueError(
                    f"y must have one value per point of x; got {len(values)} values for "
                    f"{len(points)} points"
                )
            noises = _per_point(noise_var, len(points), "noise_var", "value")
            seeds = _per_point(seed, len(points), "seed", "label")
        else:
            raise ValueError(
                f"x must be one point of {d} numbers or a list of such points; got {x!r}"
            )
        for i, v in enumerate(values):
            if not _is_finite(v):
                name = "y" if xs.ndim == 1 else f"y[{i}]"
                raise ValueError(f"{name} must be a finite number; got {v!r}")
        for i, v in enumerate(noises):
            if v is not None and (not _is_finite(v) or float(v) < 0):
                name = "noise_var" if xs.ndim == 1 else f"noise_var[{i}]"
                raise ValueError(f"{name} must be None or a finite number >= 0; got {v!r}")
        for i, v in enumerate(seeds):
            if v is not None and (not is_integer(v) or v < 0):
                name = "seed" if xs.ndim == 1 else f"seed[{i}]"
                raise ValueError(f"{name} must be None or an integer >= 0; got {v!r}")
        self._X.extend(points)
        self._y.extend(float(v) for v in values)
        self._noise.extend(None if v is None else float(v) for v in noises)
        self._seeds.extend(None if v is None else int(v) for v in seeds)
        with threadpool_limits(1):  # GP matrices are tiny: BLAS threads only add contention
            self._model = self._fit()

    @property
    def _seeded(self) -> bool:
        return any(s is not None for s in self._seeds)

    def _replicate_variance(self) -> float | None:
        """The noise variance measured from replicates (``None`` without enough of them):
        the pooled within-point variance, or with seed labels the residual variance of the
        additive point + seed model."""
        keys = [tuple(np.rint(p).astype(int).tolist()) for p in self._X]
        if self._seeded:
            return additive_residual_variance(keys, self._seeds, self._y)
        groups: dict[tuple[int, ...], list[float]] = {}
        for k, v in zip(keys, self._y):
            groups.setdefault(k, []).append(v)
        return pooled_variance(groups.values())

    def _fit(self) -> _Model:
        cfg = self.config
        y = np.asarray(self._y)
        offset = float(np.mean(y)) if cfg.prior_mean == "mean" else 0.0
        yc = y - offset
        scale = cfg.y_scale if cfg.y_scale is not None else float(np.max(np.abs(yc))) or 1.0
        ls = np.asarray(cfg.length_scales)
        ls_bounds: Any = (
            np.column_stack([ls / _LENGTH_SCALE_RANGE, ls * _LENGTH_SCALE_RANGE])
            if cfg.fit_length_scales
            else "fixed"
        )
        given = np.array([np.nan if v is None else v for v in self._noise], dtype=float)
        missing = np.isnan(given)
        self._source = "given"
        if missing.any():
            pooled = self._replicate_variance()
            if pooled is not None:
                given[missing] = pooled
                missing[:] = False
                self._source = "replicates"
            else:
                self._source = "fitted"
        alpha = np.where(missing, 0.0, given) / scale**2 + _JITTER
        seeded = self._seeded
        matern = Matern(length_scale=ls, length_scale_bounds=ls_bounds, nu=2.5)
        kernel: Any = ConstantKernel(1.0, _OUTPUT_SCALE_BOUNDS) * (
            OnColumns(matern, cfg.dim) if seeded else matern)
        if seeded:
            kernel = kernel + SeedOffset(0.1, _SEED_VARIANCE_BOUNDS)
        if self._source == "fitted":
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
            gp.fit(self._design(), yc / scale)
        self._fit_warnings = sorted({str(w.message) for w in caught
                                     if issubclass(w.category, ConvergenceWarning)})
        return _Model(gp, scale, offset, alpha, seeded)

    def _design(self) -> np.ndarray:
        """The GP's inputs: the points, and with seed labels a label column (-1: none)."""
        if not self._seeded:
            return self.X
        labels = [NO_SEED if s is None else float(s) for s in self._seeds]
        return np.column_stack([self.X, labels])

    # ------------------------------------------------------------- diagnostics

    def diagnostics(self, effect_sd: float | None = None) -> dict[str, Any]:
        """What the fitted model and the test for a curriculum effect say about the data, in
        the objective's units.

        The GP's fit: ``signal_sd`` (the curriculum function's prior sd, ``sqrt(C)``; when
        ``signal_sd_at_bound`` it sits at the output scale's floor and is only an upper
        limit of what the fit found, not an estimate), ``noise_sd`` (one observation's noise
        sd; the root mean noise variance when they differ), ``seed_sd`` (the sd of a seed's
        offset; 0 without seed labels), ``noise_source``, ``n_observations``,
        ``posterior_range`` (max - min of the posterior mean over the told points),
        ``at_bound`` (fitted hyperparameters within 1% in log of a bound, element by element
        for vector ones, as ``"name=lower"``/``"name[i]=upper"``), ``warnings``
        (scikit-learn's convergence warnings of the fit, kept and reported rather than
        silenced) and ``log_likelihood``.

        The test for a curriculum effect (:func:`~bocurriculum.search.diagnostics.point_effect_test`,
        exact: the point x seed F test): ``test`` (``"F"``, ``"chi2"`` or ``"none"``),
        ``statistic``, ``df`` (effect, residual), ``p_value``, ``flat`` (``p >= 0.05``; None
        when untested), ``effect_sd`` (the moment estimate of the sd of the told points' true
        means), ``effect_sd_upper`` (its one-sided 95% upper bound), ``detectable_sd`` (the
        effect sd the test detects with 80% power at this design) and ``power`` at
        ``power_effect_sd`` (``effect_sd`` if given, else a quarter of one run's noise sd).
        A flat result says only that no effect larger than about ``effect_sd_upper`` is
        supported by the data; ``power`` says how often an effect of that size would have
        been seen.

        Raises:
            RuntimeError: before any observation.
        """
        model = self._model
        if model is None:
            raise RuntimeError("no diagnostics before a fit: tell at least one observation")
        gp, scale = model.gp, model.scale
        kernel = gp.kernel_
        signal = find(kernel, ConstantKernel)
        offsets = find(kernel, SeedOffset)
        signal_var = float(signal.constant_value) if signal is not None else 0.0  # type: ignore[attr-defined]
        seed_var = float(offsets.variance) if offsets is not None else 0.0  # type: ignore[attr-defined]
        at_bound = hyperparameters_at_bound(kernel, _AT_BOUND)
        told = self.X
        mean = self.posterior(told)[0] if len(told) else np.zeros(1)
        noise_sd = math.sqrt(float(np.mean(self.noise_var)))
        keys = [tuple(np.rint(p).astype(int).tolist()) for p in told]
        given = self._source == "given"
        test = point_effect_test(keys, self._seeds, self._y,
                                 noise_var=list(self.noise_var) if given else None,
                                 level=FLAT_LEVEL)
        stated = (0.25 * noise_sd) if effect_sd is None else float(effect_sd)
        return {
            "signal_sd": math.sqrt(signal_var) * scale,
            "signal_sd_at_bound": "constant_value=lower" in at_bound,
            "noise_sd": noise_sd,
            "seed_sd": math.sqrt(seed_var) * scale,
            "noise_source": self._source,
            "n_observations": self.n_observations,
            "posterior_range": float(np.max(mean) - np.min(mean)),
            "at_bound": at_bound,
            "warnings": list(self._fit_warnings),
            "log_likelihood": float(gp.log_marginal_likelihood_value_),
            "test": test.method,
            "statistic": None if test.statistic is None else _finite_or_none(test.statistic),
            "df": [test.df_effect, test.df_resid],
            "p_value": test.p_value,
            "flat": test.flat,
            "effect_sd": _finite_or_none(test.effect_sd),
            "effect_sd_upper": _finite_or_none(test.effect_upper()),
            "detectable_sd": _finite_or_none(test.detectable_sd()),
            "power": _finite_or_none(test.power(stated)),
            "power_effect_sd": stated,
        }

    # --------------------------------------------------------------- recommend

    def ranked(self, k: int | None = None) -> list[tuple[Point, float]]:
        """The distinct told points by posterior mean, highest first, with their means.

        Ties keep the order in which the points were first told.

        Args:
            k: how many to return (>= 1); default all.

        Raises:
            ValueError: on an invalid ``k``.
            RuntimeError: before any observation.
        """
        if k is not None and (not is_integer(k) or k < 1):
            raise ValueError(f"k must be None or an integer >= 1; got {k!r}")
        if self._model is None:
            raise RuntimeError("nothing to rank: tell at least one observation first")
        seen: dict[tuple[int, ...], None] = {}
        for p in self._X:
            seen.setdefault(tuple(np.rint(p).astype(int).tolist()), None)
        points = [list(p) for p in seen]
        mean, _ = self.posterior(np.array(points, dtype=float))
        order = sorted(range(len(points)), key=lambda i: (-mean[i], i))
        return [(points[i], float(mean[i])) for i in order[:k]]

    def recommend(self) -> Point:
        """The told point with the highest posterior mean (the in-sample best by model
        prediction, as Ax recommends): on a noisy objective a better pick than the point of
        the highest observed value, which is the luckiest draw."""
        return self.ranked(1)[0][0]

    # ------------------------------------------------------------- posterior

    def _as_matrix(self, X: Any) -> np.ndarray:
        arr = np.asarray(X, dtype=float)
        d = self.config.dim
        if arr.ndim == 1:
            arr = arr[None, :]
        if arr.ndim != 2 or arr.shape[1] != d or not np.all(np.isfinite(arr)):
            raise ValueError(
                f"X must be finite points of {d} coordinates, shape (m, {d}) or "
                f"({d},); got shape {np.shape(X)}"
            )
        return arr

    def posterior(self, X: Any) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and standard deviation of the latent function.

        Before any ``tell`` this is the prior: mean 0, std ``sqrt(C) * y_scale`` with the
        initial ``C = 1`` (``y_scale`` 1 when not set). After, the mean reverts to the prior
        mean (0, or the mean of the told values) away from the data.

        Args:
            X: points, shape ``(m, d)`` or ``(d,)``; need not be integers or inside the box.

        Returns:
            ``(mean, std)``, each of shape ``(m,)``, in the units of ``y``.
        """
        arr = self._as_matrix(X)
        if self._model is None:
            s = self.config.y_scale or 1.0
            return np.zeros(len(arr)), np.full(len(arr), s)
        mean, std = self._model.predict(arr)
        return mean * self._model.scale + self._model.offset, std * self._model.scale

    def ucb(self, X: Any) -> np.ndarray:
        """UCB ``mean + ucb_lambda * std`` at ``X`` (shape ``(m, d)`` or ``(d,)``), units of y."""
        mean, std = self.posterior(X)
        return mean + self.config.ucb_lambda * std

    # ------------------------------------------------------------------- ask

    def ask(
        self,
        n: int = 1,
        pending: Sequence[Sequence[int]] | None = None,
        exclude: Sequence[Sequence[int]] | None = None,
    ) -> list[Point]:
        """Suggests ``n`` distinct points to evaluate next.

        Each is the valid integer point of highest UCB near the UCB maximiser, rounded, made
        strictly increasing, and moved to the best nearby unused point if it equals an
        observed, pending, excluded or earlier batch point. The maximiser is found by bounded
        L-BFGS-B (inside the box) from ``n_restarts`` random starts and the best of
        ``n_candidates`` random points, all starts solved as one batched problem. Batches
        use the kriging believer (see the class docstring). Before any observation the
        points are drawn uniformly at random.

        Args:
            n: number of points (>= 1).
            pending: points being evaluated now; they are fantasised and never returned.
            exclude: points never to return but not fantasised (e.g. failed evaluations).

        Returns:
            ``n`` points, each a list of ``d`` strictly increasing ints inside the bounds.

        Raises:
            ValueError: on invalid ``n``, ``pending`` or ``exclude``.
            RuntimeError: if every valid point is already used.
        """
        if not is_integer(n) or n < 1:
            raise ValueError(f"n must be an integer >= 1; got {n!r}")
        pend = [validate_point(p, self._box, f"pending[{i}]") for i, p in enumerate(pending or [])]
        excl = [validate_point(p, self._box, f"exclude[{i}]") for i, p in enumerate(exclude or [])]
        used = {tuple(np.rint(p).astype(int).tolist()) for p in [*self._X, *pend, *excl]}
        rng = np.random.default_rng([self.config.seed, len(self._y), len(pend), len(excl), n])
        base = self._model
        if base is None:
            return self._random_points(n, used, rng)
        fantasies = list(pend)
        out: list[Point] = []
        with threadpool_limits(1):  # GP matrices are tiny: BLAS threads only add contention
            for _ in range(n):
                model = self._conditioned(base, fantasies) if fantasies else base
                point = self._maximise(model, used, rng)
                out.append(point)
                used.add(tuple(point))
                fantasies.append(np.asarray(point, dtype=float))
        return out

    def _random_points(self, n: int, used: set[tuple[int, ...]], rng: np.random.Generator
                       ) -> list[Point]:
        lo, hi = self._box[:, 0], self._box[:, 1]
        out: list[Point] = []
        for _ in range(1000 * n):
            p = to_feasible(lo + rng.random(len(lo)) * (hi - lo), self._box).tolist()
            if tuple(p) not in used:
                out.append(p)
                used.add(tuple(p))
                if len(out) == n:
                    return out
        raise RuntimeError(f"found only {len(out)} unused valid points of {n} asked for")

    def _conditioned(self, base: _Model, fantasies: list[np.ndarray]) -> _Model:
        """``base`` conditioned on fantasies at its posterior mean, hyperparameters kept."""
        F = np.asarray(fantasies, dtype=float)
        alpha = np.concatenate([base.alpha, np.full(len(F), _JITTER)])
        gp = GaussianProcessRegressor(
            kernel=base.gp.kernel_, alpha=alpha, normalize_y=False, optimizer=None
        )
        gp.fit(np.vstack([self._design(), base.inputs(F)]),
               np.concatenate([base.gp.y_train_, base.gp.predict(base.inputs(F))]))
        return _Model(gp, base.scale, base.offset, alpha, base.seeded)

    def _maximise(self, model: _Model, used: set[tuple[int, ...]], rng: np.random.Generator
                  ) -> Point:
        cfg = self.config
        lo = self._box[:, 0].astype(float)
        width = (self._box[:, 1] - self._box[:, 0]).astype(float)
        d = cfg.dim

        def acq(U: np.ndarray) -> np.ndarray:
            mean, std = model.predict(lo + U * width)
            return mean + cfg.ucb_lambda * std

        steps = np.vstack([np.zeros(d), _FD_STEP * np.eye(d), -_FD_STEP * np.eye(d)])

        def neg_acq_and_grad(flat: np.ndarray) -> tuple[float, np.ndarray]:
            # All starts at once (as BoTorch does): the sum of their UCBs is separable, so its
            # gradient is each start's own, and one batched prediction at every start and its
            # 2d central-difference neighbours serves them all.
            U = flat.reshape(-1, d)
            a = acq((U[:, None, :] + steps[None, :, :]).reshape(-1, d)).reshape(len(U), -1)
            grad = (a[:, 1 : d + 1] - a[:, d + 1 :]) / (2 * _FD_STEP)
            return -float(a[:, 0].sum()), -grad.ravel()

        candidates = rng.random((cfg.n_candidates, d))
        best_candidate = candidates[int(np.argmax(acq(candidates)))]
        starts = np.vstack([rng.random((cfg.n_restarts, d)), best_candidate])
        res = minimize(neg_acq_and_grad, starts.ravel(), jac=True, method="L-BFGS-B",
                       bounds=[(0.0, 1.0)] * starts.size)
        optima = np.vstack([best_candidate, np.clip(res.x.reshape(-1, d), 0.0, 1.0)])
        centre = to_feasible(lo + optima[int(np.argmax(acq(optima)))] * width, self._box)
        local = to_feasible(lo + optima * width, self._box)

        radius = 1
        while radius <= 2 * int(width.max()):
            pool = np.unique(np.vstack([local, self._neighbours(centre, radius, rng)]), axis=0)
            free = np.array([tuple(p) not in used for p in pool.tolist()], dtype=bool)
            if free.any():
                pool = pool[free]
                values = acq((pool - lo) / width)
                return pool[int(np.argmax(values))].tolist()
            radius *= 2
        raise RuntimeError(
            "every valid point near the UCB maximum is observed, pending or excluded; the "
            "search space is exhausted"
        )

    def _neighbours(self, centre: np.ndarray, radius: int, rng: np.random.Generator
                    ) -> np.ndarray:
        """Valid integer points within ``radius`` (per coordinate) of ``centre``."""
        d = self.config.dim
        if (2 * radius + 1) ** d <= _NEIGHBOURHOOD_MAX:
            offsets = np.array(list(itertools.product(range(-radius, radius + 1), repeat=d)))
        else:
            offsets = rng.integers(-radius, radius + 1, size=(_NEIGHBOURHOOD_MAX, d))
        return to_feasible(centre[None, :] + offsets, self._box)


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


def _per_point(value: Any, n: int, name: str, what: str) -> list[Any]:
    """``value`` for each of ``n`` points: a sequence of ``n``, or one value for all."""
    out = list(value) if isinstance(value, (Sequence, np.ndarray)) else [value] * n
    if len(out) != n:
        raise ValueError(f"{name} must have one {what} per point of x; got {len(out)} for "
                         f"{n} points")
    return out


def _finite_or_none(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def _is_finite(value: Any) -> bool:
    return (not isinstance(value, bool)
            and isinstance(value, (int, float, np.floating, np.integer))
            and math.isfinite(float(value)))


@dataclass(frozen=True, eq=False)
class PosteriorGrid:
    """GP posterior over a 2-D slice of the box, for plotting.

    Attributes:
        dims: the two coordinates ``(i, j)`` that vary.
        axis_i: values of coordinate ``i``, shape ``(n,)``.
        axis_j: values of coordinate ``j``, shape ``(n,)``.
        mean: posterior mean, shape ``(n, n)``; ``mean[a, b]`` is at
            ``x[i] = axis_i[a], x[j] = axis_j[b]``.
        std: posterior standard deviation, same shape and layout.
        fixed: the full point whose other coordinates are held at their values.
        feasible: whether each grid point is strictly increasing (always true for boxes
            whose ranges do not overlap), same shape.
        observed: observed points projected on ``(i, j)``, shape ``(m, 2)``.
        observed_y: their values, shape ``(m,)``.
    """

    dims: tuple[int, int]
    axis_i: np.ndarray
    axis_j: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    fixed: tuple[float, ...]
    feasible: np.ndarray
    observed: np.ndarray
    observed_y: np.ndarray


def posterior_grid(
    optimizer: CurriculumBO,
    dims: tuple[int, int] = (0, 1),
    fixed: Sequence[float] | None = None,
    n: int = 50,
) -> PosteriorGrid:
    """Posterior mean and std on an ``n x n`` grid over two coordinates of the box.

    Args:
        optimizer: the optimiser whose GP to read.
        dims: the two distinct coordinates to vary.
        fixed: a full point giving the values of the other coordinates (its values at
            ``dims`` are ignored); default the recommended point (highest posterior mean),
            or the box centre before any observation.
        n: grid points per axis (>= 2).

    Returns:
        A :class:`PosteriorGrid`.

    Raises:
        ValueError: on invalid ``dims``, ``fixed`` or ``n``.
    """
    box = optimizer.bounds
    d = len(box)
    if (len(dims) != 2 or not all(is_integer(v) and 0 <= v < d for v in dims)
            or dims[0] == dims[1]):
        raise ValueError(f"dims must be two distinct coordinates in [0, {d}); got {dims!r}")
    if not is_integer(n) or n < 2:
        raise ValueError(f"n (grid points per axis) must be an integer >= 2; got {n!r}")
    if fixed is None:
        base = (np.asarray(optimizer.recommend(), dtype=float) if optimizer.n_observations
                else box.mean(axis=1))
    else:
        base = np.asarray(fixed, dtype=float)
        if base.shape != (d,) or not np.all(np.isfinite(base)):
            raise ValueError(f"fixed must be a point of {d} finite numbers; got {fixed!r}")
    i, j = int(dims[0]), int(dims[1])
    axis_i = np.linspace(box[i, 0], box[i, 1], n)
    axis_j = np.linspace(box[j, 0], box[j, 1], n)
    gi, gj = np.meshgrid(axis_i, axis_j, indexing="ij")
    pts = np.tile(base.astype(float), (n * n, 1))
    pts[:, i], pts[:, j] = gi.ravel(), gj.ravel()
    mean, std = optimizer.posterior(pts)
    return PosteriorGrid(
        dims=(i, j),
        axis_i=axis_i,
        axis_j=axis_j,
        mean=mean.reshape(n, n),
        std=std.reshape(n, n),
        fixed=tuple(float(v) for v in base),
        feasible=np.all(np.diff(pts, axis=1) > 0, axis=1).reshape(n, n),
        observed=optimizer.X[:, [i, j]],
        observed_y=optimizer.y,
    )
