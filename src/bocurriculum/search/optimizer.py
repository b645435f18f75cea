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
deviation of the latent function (observation noise excluded).

This module is the ask/tell loop over the parts, divided as BoTorch divides them: the model
(:mod:`.model`: the GP, its noise, the kriging believer), the acquisition and its
maximisation over integer points (:mod:`.acquisition`), the test for a curriculum effect and
the hyperparameters at a bound (:mod:`.diagnostics`), the posterior on a grid for figures
(:mod:`.posterior`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from sklearn.gaussian_process.kernels import ConstantKernel, Matern
from threadpoolctl import threadpool_limits

from bocurriculum.search.acquisition import maximise_ucb, unused_random_points
from bocurriculum.search.diagnostics import hyperparameters_at_bound, point_effect_test
from bocurriculum.search.kernels import NO_SEED, SeedOffset, find
from bocurriculum.search.model import (
    JITTER,
    GPModel,
    additive_residual_variance,
    condition,
    fit_gp,
    pooled_variance,
)
from bocurriculum.search.space import Point, is_integer, validate_bounds, validate_point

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
        self._model: GPModel | None = None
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
        return (self._model.alpha - JITTER + self._model.noise) * self._model.scale**2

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
            self._model, self._source, self._fit_warnings = fit_gp(
                self.config, self._design(), self._y, self._noise, self._seeded,
                self._replicate_variance)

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
            return unused_random_points(self._box, n, used, rng)
        fantasies = list(pend)
        out: list[Point] = []
        with threadpool_limits(1):  # GP matrices are tiny: BLAS threads only add contention
            for _ in range(n):
                model = condition(base, self._design(), fantasies) if fantasies else base
                point = maximise_ucb(model, self._box, self.config.ucb_lambda,
                                     self.config.n_candidates, self.config.n_restarts, used,
                                     rng)
                out.append(point)
                used.add(tuple(point))
                fantasies.append(np.asarray(point, dtype=float))
        return out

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


