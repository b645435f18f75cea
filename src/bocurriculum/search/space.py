"""The search space: a box of strictly increasing integer vectors.

A point is a vector of ``d`` integers ``x[0] < x[1] < ... < x[d-1]`` with
``bounds[i][0] <= x[i] <= bounds[i][1]`` (for a curriculum: changepoints, in episodes). The
functions here validate such boxes and points, map real-valued vectors onto the nearest valid
point, and lay out the warm-up design. They know nothing of what the vectors mean.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

Point = list[int]


def is_integer(value: object) -> bool:
    """Whether ``value`` is a Python or numpy integer (not a bool)."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def validate_bounds(bounds: Sequence[Sequence[float]], field: str = "bounds") -> np.ndarray:
    """Checks a box and returns it as an integer array.

    Args:
        bounds: ``d`` pairs ``(lower, upper)`` of integers with ``lower < upper``; the box must
            hold at least one strictly increasing integer vector.
        field: name used in error messages.

    Returns:
        Array of shape ``(d, 2)``, dtype int64.

    Raises:
        ValueError: naming the rule broken and the value given.
    """
    try:
        arr = np.asarray(bounds, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(
            f"{field} must be a sequence of (lower, upper) pairs of numbers; got {bounds!r}"
        ) from None
    if arr.ndim != 2 or arr.shape[0] < 1 or arr.shape[1] != 2:
        raise ValueError(
            f"{field} must have shape (d, 2) with d >= 1, one (lower, upper) pair per dimension; "
            f"got shape {arr.shape} from {bounds!r}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{field} must be finite; got {arr.tolist()}")
    if not np.all(arr == np.round(arr)):
        raise ValueError(f"{field} must be integers (points are integer vectors); got {arr.tolist()}")
    for i, (lo, hi) in enumerate(arr):
        if not lo < hi:
            raise ValueError(
                f"{field}[{i}] must have lower < upper; got ({lo:g}, {hi:g}); swap or widen it"
            )
    ints = arr.astype(np.int64)
    # The smallest strictly increasing vector inside the box exists iff this chain stays in it.
    lowest = ints[0, 0]
    for i in range(1, len(ints)):
        lowest = max(ints[i, 0], lowest + 1)
        if lowest > ints[i, 1]:
            raise ValueError(
                f"{field} must admit a strictly increasing integer point; dimension {i} cannot "
                f"exceed dimension {i - 1} within {ints.tolist()}; raise the upper bound of "
                f"dimension {i}"
            )
    return ints


def validate_point(
    x: Sequence[float], bounds: np.ndarray, field: str = "x"
) -> np.ndarray:
    """Checks that ``x`` has one finite coordinate per dimension, inside the box.

    Args:
        x: candidate point.
        bounds: validated box, shape ``(d, 2)``.
        field: name used in error messages.

    Returns:
        ``x`` as a float array of shape ``(d,)``.

    Raises:
        ValueError: naming the rule broken and the value given.
    """
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{field} must be a sequence of numbers; got {x!r}") from None
    d = len(bounds)
    if arr.shape != (d,):
        raise ValueError(f"{field} must have {d} coordinates (one per dimension); got {x!r}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{field} must be finite; got {arr.tolist()}")
    outside = (arr < bounds[:, 0]) | (arr > bounds[:, 1])
    if np.any(outside):
        i = int(np.flatnonzero(outside)[0])
        raise ValueError(
            f"{field} must lie inside the bounds; coordinate {i} is {arr[i]:g}, outside "
            f"[{bounds[i, 0]}, {bounds[i, 1]}] (x={arr.tolist()})"
        )
    return arr


def to_feasible(x: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """Maps real vectors onto nearby strictly increasing integer points inside the box.

    Rounds, clips into the box, then pushes coordinates up (left to right) and down (right to
    left) by the least amount that restores ``x[i] < x[i+1]``. For a box accepted by
    :func:`validate_bounds` the result is always a valid point.

    Args:
        x: array of shape ``(d,)`` or ``(m, d)``.
        bounds: validated box, shape ``(d, 2)``.

    Returns:
        Integer array with the shape of ``x``.
    """
    pts = np.atleast_2d(np.asarray(x, dtype=float))
    lo, hi = bounds[:, 0], bounds[:, 1]
    out = np.clip(np.rint(pts), lo, hi).astype(np.int64)
    for i in range(1, out.shape[1]):
        out[:, i] = np.maximum(out[:, i], out[:, i - 1] + 1)
    out[:, -1] = np.minimum(out[:, -1], hi[-1])
    for i in range(out.shape[1] - 2, -1, -1):
        out[:, i] = np.minimum(np.minimum(out[:, i], hi[i]), out[:, i + 1] - 1)
    return out[0] if np.ndim(x) == 1 else out


def is_feasible(x: Sequence[float], bounds: np.ndarray) -> bool:
    """Whether ``x`` is a strictly increasing integer vector inside the box."""
    arr = np.asarray(x, dtype=float)
    return bool(
        arr.shape == (len(bounds),)
        and np.all(arr == np.round(arr))
        and np.all(arr >= bounds[:, 0])
        and np.all(arr <= bounds[:, 1])
        and np.all(np.diff(arr) > 0)
    )


def warmup_points(bounds: Sequence[Sequence[float]], n: int) -> list[Point]:
    """Warm-up design: ``n`` points evenly spaced along the box diagonal.

    Point ``k`` sits at fraction ``(k + 0.5) / n`` of the way from the lower corner to the upper
    corner (the centres of ``n`` equal segments, so no point lies on a corner), mapped to the
    nearest valid point. It is *like* the authors' design, not the same: for bounds
    ``[[150, 250], [330, 450], [730, 830]]`` and ``n = 5`` it gives
    ``[160, 342, 740], [180, 366, 760], [200, 390, 780], [220, 414, 800], [240, 438, 820]``,
    while their five points (``Setting.warmup``, used by the study where a setting has them)
    are ``[158, 334, 735], [178, 365, 748], [198, 396, 775], [218, 427, 795],
    [238, 442, 820]``: up to 13 episodes away, and the middle one is their manual curriculum.

    Args:
        bounds: ``d`` pairs ``(lower, upper)``, see :func:`validate_bounds`.
        n: number of points, at least 1.

    Returns:
        ``n`` distinct points, each a list of ``d`` strictly increasing ints.

    Raises:
        ValueError: if the bounds are invalid, ``n < 1``, or the box is too narrow for ``n``
            distinct points on its diagonal.
    """
    box = validate_bounds(bounds)
    if not is_integer(n) or n < 1:
        raise ValueError(f"n (number of warm-up points) must be an integer >= 1; got {n!r}")
    t = (np.arange(n) + 0.5) / n
    pts = to_feasible(box[:, 0] + t[:, None] * (box[:, 1] - box[:, 0]), box)
    if len({tuple(p) for p in pts.tolist()}) != n:
        raise ValueError(
            f"n={n} warm-up points along the diagonal of {box.tolist()} are not distinct after "
            "rounding to integers; use fewer points or a wider box"
        )
    return pts.tolist()


def random_points(bounds: Sequence[Sequence[float]], n: int, seed: int,
                  exclude: Sequence[Sequence[int]] = (), max_draws: int = 100_000
                  ) -> list[Point]:
    """``n`` points drawn uniformly among the feasible ones (random search's design).

    Each coordinate is drawn uniformly among the integers of its bounds; a draw that is not
    strictly increasing, or repeats an earlier point or one of ``exclude`` (the warm-up), is
    rejected and drawn again. So every feasible point is equally likely, and the points are
    distinct. The same ``seed`` gives the same points.

    Raises:
        ValueError: on invalid bounds or ``n``, or if ``n`` distinct new points are not found
            within ``max_draws`` draws (the box holds too few feasible points).
    """
    box = validate_bounds(bounds)
    if not is_integer(n) or n < 0:
        raise ValueError(f"n (number of random points) must be an integer >= 0; got {n!r}")
    rng = np.random.default_rng(np.random.SeedSequence([0x7A4D, int(seed)]))
    seen = {tuple(int(v) for v in p) for p in exclude}
    lo, hi = box[:, 0].astype(np.int64), box[:, 1].astype(np.int64)
    out: list[Point] = []
    for _ in range(max_draws):
        if len(out) == n:
            return out
        p = rng.integers(lo, hi + 1)
        key = tuple(int(v) for v in p)
        if np.all(np.diff(p) > 0) and key not in seen:
            seen.add(key)
            out.append(list(key))
    if len(out) == n:
        return out
    raise ValueError(f"found only {len(out)} of {n} distinct feasible points in "
                     f"{box.tolist()} within {max_draws} draws; use fewer trials or wider bounds")
