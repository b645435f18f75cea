"""Placement of static rectangular obstacles on a track (pure functions).

Rules, as in the authors' code (see ``shared/notes/original-code.md``): walking along the track,
tile ``i`` gets an obstacle when a uniform draw is below ``p``, the tile has no kerb, and more
than ``MIN_GAP`` tiles lie since the previous obstacle (so none in the first ``MIN_GAP + 1``
tiles either). An obstacle is one tile long and half the road wide, on the left or the right
half (50/50); the road tile keeps the other half.

Two draws are consumed per tile whatever the outcome, so the obstacles of a track depend only on
the obstacle stream and ``p``, never on which earlier tiles happened to qualify.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bocurriculum.envs.track import Point, Track

MIN_GAP = 20
LEFT, RIGHT = -1, 1


@dataclass(frozen=True)
class Obstacle:
    """An obstacle on tile ``tile``, covering its ``side`` half (``-1`` left, ``+1`` right of the
    direction of travel)."""

    tile: int
    side: int


def place_obstacles(rng: np.random.Generator, track: Track, prob: float) -> list[Obstacle]:
    """Choose the obstacle tiles of ``track``.

    Args:
        rng: the obstacle stream (separate from the track's, so ``prob`` never changes a track).
        track: the track.
        prob: probability ``p`` in ``[0, 1]`` that an eligible tile gets an obstacle.
    """
    n = len(track)
    draws = rng.random((n, 2))
    obstacles = []
    last = 0
    for i in range(n):
        if draws[i, 0] < prob and not track.border[i] and i - last > MIN_GAP:
            obstacles.append(Obstacle(i, LEFT if draws[i, 1] < 0.5 else RIGHT))
            last = i
    return obstacles


def split_tile(quad: list[Point], centre1: Point, centre2: Point, side: int):
    """Split road quad ``[l1, r1, r2, l2]`` of a tile into (obstacle half, remaining road half)."""
    l1, r1, r2, l2 = quad
    left = [l1, centre1, centre2, l2]
    right = [centre1, r1, r2, centre2]
    return (left, right) if side == LEFT else (right, left)
