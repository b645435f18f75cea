"""The acquisition and its maximisation over the box of strictly increasing integer vectors.

The acquisition is UCB, ``mu(x) + lambda * sigma(x)`` with ``sigma`` the posterior standard
deviation of the latent function (observation noise excluded; :func:`ucb`). Note ``lambda``
multiplies the standard deviation; BoTorch's ``UpperConfidenceBound(beta)`` uses
``sqrt(beta)``, so the default ``lambda = 1.9`` is ``beta = 3.61`` there.
:func:`maximise_ucb` finds its best unused integer point (bounded L-BFGS-B in the unit box,
then the integer neighbourhood of the optimum); :func:`unused_random_points` draws the points
of an optimiser told nothing yet.
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy.optimize import minimize

from bocurriculum.search.model import GPModel
from bocurriculum.search.space import Point, to_feasible

_FD_STEP = 1e-4  # central-difference step for the UCB gradient, in unit-box coordinates
_NEIGHBOURHOOD_MAX = 20_000  # integer points scored around the continuous optimum at once


def ucb(model: GPModel, X: np.ndarray, ucb_lambda: float) -> np.ndarray:
    """UCB ``mean + ucb_lambda * std`` of the latent function at ``X``, in the model's
    units (``(y - offset) / scale``: the same argmax as in the units of ``y``)."""
    mean, std = model.predict(X)
    return mean + ucb_lambda * std


def maximise_ucb(model: GPModel, box: np.ndarray, ucb_lambda: float, n_candidates: int,
                 n_restarts: int, used: set[tuple[int, ...]], rng: np.random.Generator
                 ) -> Point:
    """The unused valid integer point of highest UCB (:func:`ucb`) near its maximiser.

    The maximiser of UCB in the unit box is found by bounded L-BFGS-B from ``n_restarts``
    random starts and the best of ``n_candidates`` random points, all starts solved as one
    batched problem; the point returned is the best unused point among the rounded optima
    and the integer neighbourhood of the best one, widened until one is free.

    Raises:
        RuntimeError: if every valid point near the maximum is in ``used``.
    """
    lo = box[:, 0].astype(float)
    width = (box[:, 1] - box[:, 0]).astype(float)
    d = len(box)

    def acq(U: np.ndarray) -> np.ndarray:
        return ucb(model, lo + U * width, ucb_lambda)

    steps = np.vstack([np.zeros(d), _FD_STEP * np.eye(d), -_FD_STEP * np.eye(d)])

    def neg_acq_and_grad(flat: np.ndarray) -> tuple[float, np.ndarray]:
        # All starts at once (as BoTorch does): the sum of their UCBs is separable, so its
        # gradient is each start's own, and one batched prediction at every start and its
        # 2d central-difference neighbours serves them all.
        U = flat.reshape(-1, d)
        a = acq((U[:, None, :] + steps[None, :, :]).reshape(-1, d)).reshape(len(U), -1)
        grad = (a[:, 1 : d + 1] - a[:, d + 1 :]) / (2 * _FD_STEP)
        return -float(a[:, 0].sum()), -grad.ravel()

    candidates = rng.random((n_candidates, d))
    best_candidate = candidates[int(np.argmax(acq(candidates)))]
    starts = np.vstack([rng.random((n_restarts, d)), best_candidate])
    res = minimize(neg_acq_and_grad, starts.ravel(), jac=True, method="L-BFGS-B",
                   bounds=[(0.0, 1.0)] * starts.size)
    optima = np.vstack([best_candidate, np.clip(res.x.reshape(-1, d), 0.0, 1.0)])
    centre = to_feasible(lo + optima[int(np.argmax(acq(optima)))] * width, box)
    local = to_feasible(lo + optima * width, box)

    radius = 1
    while radius <= 2 * int(width.max()):
        pool = np.unique(np.vstack([local, neighbours(centre, radius, box, rng)]), axis=0)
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


def neighbours(centre: np.ndarray, radius: int, box: np.ndarray, rng: np.random.Generator
               ) -> np.ndarray:
    """Valid integer points within ``radius`` (per coordinate) of ``centre``."""
    d = len(box)
    if (2 * radius + 1) ** d <= _NEIGHBOURHOOD_MAX:
        offsets = np.array(list(itertools.product(range(-radius, radius + 1), repeat=d)))
    else:
        offsets = rng.integers(-radius, radius + 1, size=(_NEIGHBOURHOOD_MAX, d))
    return to_feasible(centre[None, :] + offsets, box)


def unused_random_points(box: np.ndarray, n: int, used: set[tuple[int, ...]],
                         rng: np.random.Generator) -> list[Point]:
    """``n`` valid points drawn uniformly in the box and made feasible, none in ``used``
    (they are added to it)."""
    lo, hi = box[:, 0], box[:, 1]
    out: list[Point] = []
    for _ in range(1000 * n):
        p = to_feasible(lo + rng.random(len(lo)) * (hi - lo), box).tolist()
        if tuple(p) not in used:
            out.append(p)
            used.add(tuple(p))
            if len(out) == n:
                return out
    raise RuntimeError(f"found only {len(out)} unused valid points of {n} asked for")
