"""Two small scikit-learn kernels that let the GP of the search model a per-seed offset.

Every trial of a search trains with the same seeds, so a seed that is lucky is lucky for
every curriculum: its offset is shared by all points (the common random numbers of the
design). The model of :class:`~bocurriculum.search.optimizer.CurriculumBO`, when told seed
labels, is

``y(x, s) = f(x) + b_s + e``, ``f ~ GP(m, C * Matern(x, x'))``, ``b_s ~ N(0, v_s)``,
``e ~ N(0, v_n)``,

which is the kernel ``C * Matern`` on the curriculum coordinates plus ``v_s * [s == s']``
on a seed-label column. scikit-learn has no notion of a kernel acting on some input columns
only (GPyTorch's ``active_dims``), so :class:`OnColumns` supplies it, and
:class:`SeedOffset` is the label kernel. Both follow scikit-learn's kernel protocol
(hyperparameters on a log scale, gradients for the marginal-likelihood fit), so
:class:`~sklearn.gaussian_process.GaussianProcessRegressor` fits and predicts with them
unchanged.

A negative seed label means "no seed": such a row has no offset. Predictions of the latent
curriculum function ``f`` use the label ``-1``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from sklearn.gaussian_process.kernels import Hyperparameter, Kernel

NO_SEED = -1.0


class SeedOffset(Kernel):
    """``k(a, b) = variance * [seed(a) == seed(b) >= 0]``, reading the seed label in the last
    input column.

    Args:
        variance: the variance of a seed's offset (in the GP's target units).
        variance_bounds: bounds of its fit, a pair, or ``"fixed"``.
    """

    def __init__(self, variance: float = 1.0,
                 variance_bounds: tuple[float, float] | str = (1e-6, 1e4)) -> None:
        self.variance = variance
        self.variance_bounds = variance_bounds

    @property
    def hyperparameter_variance(self) -> Hyperparameter:
        return Hyperparameter("variance", "numeric", self.variance_bounds)

    def _same(self, X: np.ndarray, Y: np.ndarray | None) -> np.ndarray:
        s = np.asarray(X, dtype=float)[:, -1]
        t = s if Y is None else np.asarray(Y, dtype=float)[:, -1]
        return ((s[:, None] == t[None, :]) & (s[:, None] >= 0)).astype(float)

    def __call__(self, X: Any, Y: Any = None, eval_gradient: bool = False) -> Any:
        if eval_gradient and Y is not None:
            raise ValueError("the gradient is only defined for Y = None")
        K = self.variance * self._same(X, Y)
        if not eval_gradient:
            return K
        if self.hyperparameter_variance.fixed:
            return K, np.empty((len(K), len(K), 0))
        return K, K[:, :, None].copy()  # d K / d log(variance) = K

    def diag(self, X: Any) -> np.ndarray:
        return self.variance * (np.asarray(X, dtype=float)[:, -1] >= 0).astype(float)

    def is_stationary(self) -> bool:
        return False

    @property
    def requires_vector_input(self) -> bool:
        return True

    def __repr__(self) -> str:
        return f"SeedOffset(variance={self.variance:.3g})"


class OnColumns(Kernel):
    """``kernel`` applied to the first ``n_columns`` input columns only (the others, e.g.
    the seed label, are ignored); its hyperparameters are the inner kernel's, prefixed
    ``kernel__`` as scikit-learn's composite kernels do.

    Args:
        kernel: the inner kernel.
        n_columns: how many leading columns it sees (>= 1).
    """

    def __init__(self, kernel: Kernel, n_columns: int) -> None:
        self.kernel = kernel
        self.n_columns = n_columns

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        params: dict[str, Any] = {"kernel": self.kernel, "n_columns": self.n_columns}
        if deep:
            params.update(("kernel__" + k, v) for k, v in self.kernel.get_params().items())
        return params

    @property
    def hyperparameters(self) -> list[Hyperparameter]:
        return [Hyperparameter("kernel__" + h.name, h.value_type, h.bounds, h.n_elements,
                               h.fixed) for h in self.kernel.hyperparameters]

    @property
    def theta(self) -> np.ndarray:
        return self.kernel.theta

    @theta.setter
    def theta(self, theta: np.ndarray) -> None:
        self.kernel.theta = theta

    @property
    def bounds(self) -> np.ndarray:
        return self.kernel.bounds

    def __eq__(self, other: object) -> bool:
        return (type(self) is type(other) and self.kernel == other.kernel  # type: ignore[attr-defined]
                and self.n_columns == other.n_columns)  # type: ignore[attr-defined]

    def _take(self, X: Any) -> np.ndarray | None:
        return None if X is None else np.asarray(X, dtype=float)[:, : self.n_columns]

    def __call__(self, X: Any, Y: Any = None, eval_gradient: bool = False) -> Any:
        return self.kernel(self._take(X), self._take(Y), eval_gradient=eval_gradient)

    def diag(self, X: Any) -> np.ndarray:
        return self.kernel.diag(self._take(X))

    def is_stationary(self) -> bool:
        return self.kernel.is_stationary()

    @property
    def requires_vector_input(self) -> bool:
        return True

    def __repr__(self) -> str:
        return f"{self.kernel!r}[:{self.n_columns}]"


def find(kernel: Kernel, cls: type) -> Kernel | None:
    """The first kernel of type ``cls`` inside ``kernel`` (a sum/product tree), or ``None``."""
    if isinstance(kernel, cls):
        return kernel
    for name in ("k1", "k2", "kernel"):
        inner = getattr(kernel, name, None)
        if isinstance(inner, Kernel):
            hit = find(inner, cls)
            if hit is not None:
                return hit
    return None
