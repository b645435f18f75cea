"""Pure generation of CarRacing tracks with a variable turn rate.

This follows the algorithm of Gymnasium's ``CarRacing`` (``_create_track``) and draws its random
numbers in the same order, so ``generate_track(env.np_random, 0.31)`` yields the same track as
``CarRacing-v3`` for the same seed. The turn rate ``kappa`` caps the heading change per
checkpoint step and sets the kerb threshold (``|beta1 - beta2| > 0.2 * kappa``), exactly where
Gymnasium uses its module constant ``TRACK_TURN_RATE``; it changes nothing else.

Geometry is computed with :mod:`math` (not vectorised NumPy) so the tile vertices are
bit-identical to Gymnasium's, which keeps the Box2D contacts, and hence rewards, identical.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

SCALE = 6.0
TRACK_RAD = 900 / SCALE
PLAYFIELD = 2000 / SCALE
TRACK_DETAIL_STEP = 21 / SCALE
TRACK_WIDTH = 40 / SCALE
BORDER = 8 / SCALE
BORDER_MIN_COUNT = 4
CHECKPOINTS = 12
DEFAULT_TURN_RATE = 0.31
MAX_ATTEMPTS = 1000

Point = tuple[float, float]


@dataclass(frozen=True)
class Track:
    """A closed track.

    Attributes:
        points: ``(N, 4)`` rows ``(alpha, beta, x, y)``: polar angle of the point (rad), heading
            parameter ``beta`` (rad; the direction of travel is ``(-sin beta, cos beta)``) and
            position (m). Tile ``i`` spans points ``i - 1`` to ``i`` (tile 0 closes the loop).
        border: ``(N,)`` bool, whether tile ``i`` has a red-white kerb on its outer side.
        turn_rate: the ``kappa`` it was generated with.
        attempts: how many generation attempts it took (each consumes random numbers).
    """

    points: np.ndarray
    border: np.ndarray
    turn_rate: float
    attempts: int = 1

    def __len__(self) -> int:
        return len(self.points)

    def tile_vertices(self, i: int) -> list[Point]:
        """The road quad of tile ``i`` in Gymnasium's vertex order ``[l1, r1, r2, l2]``."""
        _, beta1, x1, y1 = (float(v) for v in self.points[i])
        _, beta2, x2, y2 = (float(v) for v in self.points[i - 1])
        return [
            (x1 - TRACK_WIDTH * math.cos(beta1), y1 - TRACK_WIDTH * math.sin(beta1)),
            (x1 + TRACK_WIDTH * math.cos(beta1), y1 + TRACK_WIDTH * math.sin(beta1)),
            (x2 + TRACK_WIDTH * math.cos(beta2), y2 + TRACK_WIDTH * math.sin(beta2)),
            (x2 - TRACK_WIDTH * math.cos(beta2), y2 - TRACK_WIDTH * math.sin(beta2)),
        ]

    def road_quads(self) -> list[list[Point]]:
        """Every tile's :meth:`tile_vertices`, the same floats, with each point's cosine and
        sine computed once (a reset builds all of them)."""
        w = TRACK_WIDTH
        left, right = [], []
        for _, beta, x, y in self.points.tolist():
            c, s = math.cos(beta), math.sin(beta)
            left.append((x - w * c, y - w * s))
            right.append((x + w * c, y + w * s))
        return [[left[i], right[i], right[i - 1], left[i - 1]] for i in range(len(left))]

    def kerb_vertices(self, i: int) -> list[Point]:
        """The kerb quad of tile ``i`` (only meaningful where ``border[i]``)."""
        _, beta1, x1, y1 = (float(v) for v in self.points[i])
        _, beta2, x2, y2 = (float(v) for v in self.points[i - 1])
        side = _sign(beta2 - beta1)
        c1, s1, c2, s2 = math.cos(beta1), math.sin(beta1), math.cos(beta2), math.sin(beta2)
        return [
            (x1 + side * TRACK_WIDTH * c1, y1 + side * TRACK_WIDTH * s1),
            (x1 + side * (TRACK_WIDTH + BORDER) * c1, y1 + side * (TRACK_WIDTH + BORDER) * s1),
            (x2 + side * (TRACK_WIDTH + BORDER) * c2, y2 + side * (TRACK_WIDTH + BORDER) * s2),
            (x2 + side * TRACK_WIDTH * c2, y2 + side * TRACK_WIDTH * s2),
        ]


def generate_track(rng: np.random.Generator, turn_rate: float = DEFAULT_TURN_RATE) -> Track:
    """Generate a track, retrying as Gymnasium does until an attempt closes the loop.

    Args:
        rng: the random generator; it is advanced exactly as ``CarRacing.reset`` advances
            ``np_random``.
        turn_rate: ``kappa`` (rad per checkpoint step), ``> 0``.

    Raises:
        RuntimeError: if no attempt succeeds within ``MAX_ATTEMPTS`` (never seen in practice).
    """
    if not turn_rate > 0:
        raise ValueError(f"turn_rate must be > 0; got {turn_rate!r}")
    for attempt in range(1, MAX_ATTEMPTS + 1):
        track = try_generate_track(rng, turn_rate)
        if track is not None:
            return Track(track.points, track.border, turn_rate, attempt)
    raise RuntimeError(f"no closed track after {MAX_ATTEMPTS} attempts (turn_rate={turn_rate})")


def _checkpoints(rng: np.random.Generator) -> tuple[list[tuple[float, float, float]], float]:
    checkpoints = []
    start_alpha = 0.0
    for c in range(CHECKPOINTS):
        # Two draws per checkpoint, also for the two whose values are then overridden.
        noise = rng.uniform(0, 2 * math.pi * 1 / CHECKPOINTS)
        alpha = 2 * math.pi * c / CHECKPOINTS + noise
        rad = rng.uniform(TRACK_RAD / 3, TRACK_RAD)
        if c == 0:
            alpha, rad = 0, 1.5 * TRACK_RAD
        if c == CHECKPOINTS - 1:
            alpha = 2 * math.pi * c / CHECKPOINTS
            start_alpha = 2 * math.pi * (-0.5) / CHECKPOINTS
            rad = 1.5 * TRACK_RAD
        checkpoints.append((alpha, rad * math.cos(alpha), rad * math.sin(alpha)))
    return checkpoints, start_alpha


def _next_destination(checkpoints, alpha: float, dest_i: int) -> tuple[float, int, float, float]:
    """The first checkpoint at or beyond polar angle ``alpha``, with ``alpha`` unwrapped as
    Gymnasium leaves it (it may come back ``2 pi`` lower, and is used so afterwards)."""
    n = len(checkpoints)
    while True:
        for _ in range(n):
            dest_alpha, dest_x, dest_y = checkpoints[dest_i % n]
            if alpha <= dest_alpha:
                return alpha, dest_i, dest_x, dest_y
            dest_i += 1
            if dest_i % n == 0:
                break
        alpha -= 2 * math.pi


def _trace(checkpoints, turn_rate: float) -> list[tuple[float, float, float, float]]:
    """Steer from checkpoint to checkpoint for up to five laps, one point per step.

    The loop of Gymnasium's ``_create_track``, with the same float operations in the same
    order; the common case of :func:`_next_destination` (the current checkpoint is still
    ahead) is inlined, as are the math functions, since this runs ~1,500 times per track."""
    atan2, cos, sin = math.atan2, math.cos, math.sin
    two_pi, one_and_half_pi = 2 * math.pi, 1.5 * math.pi
    n = len(checkpoints)
    x, y, beta = 1.5 * TRACK_RAD, 0.0, 0.0
    dest_i, laps, visited_other_side = 0, 0, False
    trace = []
    append = trace.append
    for _ in range(2500):
        alpha = atan2(y, x)
        if visited_other_side and alpha > 0:
            laps += 1
            visited_other_side = False
        if alpha < 0:
            visited_other_side = True
            alpha += two_pi
        dest_alpha, dest_x, dest_y = checkpoints[dest_i % n]
        if not alpha <= dest_alpha:
            alpha, dest_i, dest_x, dest_y = _next_destination(checkpoints, alpha, dest_i)
        r1x, r1y = cos(beta), sin(beta)
        p1x, p1y = -r1y, r1x
        proj = r1x * (dest_x - x) + r1y * (dest_y - y)
        while beta - alpha > one_and_half_pi:
            beta -= two_pi
        while beta - alpha < -one_and_half_pi:
            beta += two_pi
        prev_beta = beta
        proj *= SCALE
        if proj > 0.3:
            beta -= min(turn_rate, abs(0.001 * proj))
        if proj < -0.3:
            beta += min(turn_rate, abs(0.001 * proj))
        x += p1x * TRACK_DETAIL_STEP
        y += p1y * TRACK_DETAIL_STEP
        append((alpha, prev_beta * 0.5 + beta * 0.5, x, y))
        if laps > 4:
            break
    return trace


def _sign(v: float) -> float:
    """``np.sign`` of a float, as a Python float."""
    return 1.0 if v > 0 else (-1.0 if v < 0 else (0.0 if v == 0 else v))


def _kerbs(points: list[tuple[float, float, float, float]], turn_rate: float) -> np.ndarray:
    n = len(points)
    border = np.zeros(n, dtype=bool)
    for i in range(n):
        good = True
        oneside = 0.0
        for neg in range(BORDER_MIN_COUNT):
            beta1 = points[i - neg][1]
            beta2 = points[i - neg - 1][1]
            good &= abs(beta1 - beta2) > turn_rate * 0.2
            oneside += _sign(beta1 - beta2)
        border[i] = good and abs(oneside) == BORDER_MIN_COUNT
    # In place, as Gymnasium does: kerbs spread backwards, and those that wrap past index 0
    # onto the end of the track spread again when the loop reaches them.
    for i in range(n):
        if border[i]:
            for neg in range(BORDER_MIN_COUNT):
                border[i - neg] = True
    return border


def try_generate_track(rng: np.random.Generator, turn_rate: float) -> Track | None:
    """One generation attempt; ``None`` where Gymnasium's ``_create_track`` fails."""
    checkpoints, start_alpha = _checkpoints(rng)
    trace = _trace(checkpoints, turn_rate)
    # Closed loop: between the last two passes through the start angle (second lap is kept).
    i1 = i2 = -1
    for i in range(len(trace) - 1, 0, -1):
        if trace[i][0] > start_alpha and trace[i - 1][0] <= start_alpha:
            if i2 == -1:
                i2 = i
            else:
                i1 = i
                break
    if i1 == -1 or i2 == -1:
        return None
    points = trace[i1 : i2 - 1]
    if len(points) < BORDER_MIN_COUNT + 2:
        return None
    first_beta = points[0][1]
    gx = math.cos(first_beta) * (points[0][2] - points[-1][2])
    gy = math.sin(first_beta) * (points[0][3] - points[-1][3])
    glue = math.sqrt(gx * gx + gy * gy)
    if glue > TRACK_DETAIL_STEP:
        return None
    return Track(np.array(points, dtype=np.float64), _kerbs(points, turn_rate), turn_rate)
