"""The GP's posterior over a 2-D slice of the box, for the report's figures."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from bocurriculum.search.space import is_integer

if TYPE_CHECKING:
    from bocurriculum.search.optimizer import CurriculumBO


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
