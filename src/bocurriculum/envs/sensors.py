"""The compact state observation (``obs_type="state"``): a float32 vector, each field scaled to
about ``[-1, 1]``, computed from the track geometry (precomputed per episode) by one compiled
kernel per step (``envs.kernels``).

Fields (index: meaning, scaling):

====== =====================================================================================
0-8    distance along rays to the road edge, at ``EDGE_RAY_DEG`` degrees from the car's
       heading (negative = left), divided by ``RAY_RANGE`` m, 1 = nothing within range
9-13   distance along rays to an obstacle, at ``OBSTACLE_RAY_DEG``, same scaling
14     forward speed / 100 (m/s)
15     sideways (skid) speed / 20 (m/s), positive to the right
16     angular velocity / 5 (rad/s)
17     steering angle of the front wheels / 0.42 rad
18     heading error: track direction minus car heading / pi
19     lateral offset from the centre line / (2 * half road width): +-0.5 at the road edge,
       positive to the right
20-24  track direction ``AHEAD_TILES`` tiles ahead minus car heading / pi (the curvature ahead)
25     tiles to the next obstacle ahead / ``OBSTACLE_LOOKAHEAD`` (1 = none that close)
26     side of that obstacle: -1 left, +1 right, 0 none
27     fraction of the four wheels off the road (on grass)
====== =====================================================================================
"""

from __future__ import annotations

import math

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from bocurriculum.envs.car_physics import (
    angular_velocity,
    body_angle,
    joint_angle,
    linear_velocity,
    position,
    vec_x,
    vec_y,
)
from bocurriculum.envs.kernels import state_vector
from bocurriculum.envs.obstacles import Obstacle
from bocurriculum.envs.track import TRACK_WIDTH, Track

EDGE_RAY_DEG = (-90, -60, -30, -15, 0, 15, 30, 60, 90)
OBSTACLE_RAY_DEG = (-30, -15, 0, 15, 30)
AHEAD_TILES = (3, 6, 10, 15, 25)
_A0, _A1, _A2, _A3, _A4 = AHEAD_TILES
RAY_RANGE = 50.0
OBSTACLE_LOOKAHEAD = 40
WINDOW_BEHIND, WINDOW_AHEAD = 6, 22
STATE_SIZE = len(EDGE_RAY_DEG) + len(OBSTACLE_RAY_DEG) + 6 + len(AHEAD_TILES) + 3

FIELD_NAMES: tuple[str, ...] = (
    tuple(f"edge_ray_{d:+d}" for d in EDGE_RAY_DEG)
    + tuple(f"obstacle_ray_{d:+d}" for d in OBSTACLE_RAY_DEG)
    + ("speed", "skid_speed", "angular_velocity", "steering", "heading_error", "lateral_offset")
    + tuple(f"heading_ahead_{k}" for k in AHEAD_TILES)
    + ("next_obstacle_distance", "next_obstacle_side", "wheels_off_road")
)


_LATERAL = FIELD_NAMES.index("lateral_offset")  # the field the kernel leaves to np.dot
_NEAR = 8  # the car's tile is looked for this many tiles either side of the last one
_CONE = math.radians(max(abs(d) for d in OBSTACLE_RAY_DEG))  # half-angle of the obstacle rays
_MARGIN = 1e-3  # rad and m: what the obstacle rays' reach test leaves to spare
_LOST2 = (3 * TRACK_WIDTH) ** 2


class TrackSensors:
    """Computes the state vector for one track; build a new one per episode.

    What depends only on the car's tile is precomputed per tile, once per episode: the edge
    segments of the window of tiles around it (``WINDOW_BEHIND`` behind to ``WINDOW_AHEAD``
    ahead) as rows of an ``(n, 5, J)`` array, the obstacles in that window (CSR lists of their
    sides and bounding circles), the next obstacle ahead, the tiles ``AHEAD_TILES`` ahead.
    ``observe`` then finds the car's tile, casts the edge rays against its row, the obstacle
    rays against the sides of the obstacles within reach (an obstacle whose bounding circle is
    beyond the range or outside the rays' cone by more than ``_MARGIN``, far more than any
    rounding error, cannot be hit and is skipped), and computes the scalar fields, all in
    ``envs.kernels.state_vector``. Every float is that of the plain formulation (each ray
    against each segment of the window, the same operations on the same operands), so the
    observation is bit-identical to it; ``tests/envs/test_sensors.py`` checks that against a
    reference implementation.
    """

    def __init__(self, track: Track, obstacles: list[Obstacle], obstacle_quads: list):
        pts = track.points
        n = self.n = len(pts)
        self.centre = pts[:, 2:4].copy()
        self.beta = pts[:, 1].copy()
        normal = np.stack([np.cos(self.beta), np.sin(self.beta)], axis=1)
        self.normal = normal
        self.left = self.centre - TRACK_WIDTH * normal
        self.right = self.centre + TRACK_WIDTH * normal
        self.obstacle_tiles = np.array([o.tile for o in obstacles], dtype=np.int64)
        self.obstacle_sides = np.array([o.side for o in obstacles], dtype=np.float32)
        quads = np.asarray(obstacle_quads, dtype=np.float64).reshape(-1, 4, 2)
        self.obstacle_a = quads
        self.obstacle_b = np.roll(quads, -1, axis=1)
        self.idx = 0

        # Edge segments of the window around each tile: tile j spans points j-1 -> j, so tile
        # i's window starts at points (i - WINDOW_BEHIND - 1 + k) % n and ends one point later,
        # k < width: rows of a sliding window over the edge coordinates padded around the
        # loop (start: rows 0..n-1, end: rows 1..n). Columns: the left edges, then the right.
        width = WINDOW_BEHIND + WINDOW_AHEAD + 1
        around = np.arange(-WINDOW_BEHIND - 1, n + WINDOW_AHEAD) % n  # n + width indices

        def window(left, right, first):
            return np.concatenate([sliding_window_view(left[around], width)[first : first + n],
                                   sliding_window_view(right[around], width)[first : first + n]],
                                  axis=1)

        lx, ly = self.left[:, 0], self.left[:, 1]
        rx, ry = self.right[:, 0], self.right[:, 1]
        ax = window(lx, rx, 0)  # (n, 2 width)
        ay = window(ly, ry, 0)
        ex = window(lx, rx, 1) - ax
        ey = window(ly, ry, 1) - ay
        # per tile: start x, start y, direction x, direction y, -direction y
        self._seg = np.ascontiguousarray(np.stack([ax, ay, ex, ey, -ey], axis=1))  # (n, 5, J)
        self._edge_rel = np.radians(EDGE_RAY_DEG)
        self._obst_rel = np.radians(OBSTACLE_RAY_DEG)

        # The obstacles in the window around each tile: for each, a bounding circle (centre,
        # radius) and its 4 sides as (start x, start y, direction x, direction y).
        tiles = np.arange(n)
        ahead = (self.obstacle_tiles[None, :] - tiles[:, None]) % n  # (n, K)
        oe = self.obstacle_b - self.obstacle_a  # (K, 4, 2)
        centres = quads.mean(axis=1) if len(quads) else np.zeros((0, 2))
        radii = (
            np.sqrt(((quads - centres[:, None]) ** 2).sum(-1)).max(axis=1)
            if len(quads) else np.zeros(0)
        )
        self._ocirc = np.ascontiguousarray(np.concatenate([centres, radii[:, None]], axis=1))
        self._osides = np.ascontiguousarray(np.concatenate([quads, oe], axis=2))  # (K, 4, 4)
        # Obstacle k is in the window of tiles tile_k - WINDOW_AHEAD ... tile_k + WINDOW_BEHIND
        # (mod n); each tile lists its obstacles in ascending k (CSR: tile i's are
        # _tile_obs[_tile_ptr[i] : _tile_ptr[i + 1]]).
        lists = [[] for _ in range(n)]
        for k, tile in enumerate(self.obstacle_tiles.tolist()):
            for i in sorted({(tile - a) % n for a in range(-WINDOW_BEHIND, WINDOW_AHEAD + 1)}):
                lists[i].append(k)
        self._tile_ptr = np.cumsum([0] + [len(x) for x in lists]).astype(np.int64)
        self._tile_obs = np.array([k for x in lists for k in x], dtype=np.int64)
        # The next obstacle ahead of each tile (not the tile itself) within the lookahead.
        self._next_dist = np.ones(n)
        self._next_side = np.zeros(n)
        if len(self.obstacle_tiles):
            ahead_pos = np.where(ahead > 0, ahead, np.iinfo(np.int64).max)
            k = np.argmin(ahead_pos, axis=1)
            within = ahead_pos[tiles, k] <= OBSTACLE_LOOKAHEAD
            dist = ahead[tiles, k] / OBSTACLE_LOOKAHEAD
            self._next_dist = np.where(within, dist, 1.0)
            self._next_side = np.where(within, self.obstacle_sides[k].astype(np.float64), 0.0)
        # The centre line padded by _NEAR tiles on each side, so that the tiles around any
        # tile are one contiguous run; beta of tile i + a (mod n) is _beta_ahead[i + a].
        pad = np.arange(-_NEAR, n + _NEAR) % n
        self._pcx = np.ascontiguousarray(self.centre[pad, 0])
        self._pcy = np.ascontiguousarray(self.centre[pad, 1])
        self._beta_ahead = self.beta[np.arange(n + max(AHEAD_TILES)) % n]
        self._ahead = np.array(AHEAD_TILES, dtype=np.int64)
        self._cx = self.centre[:, 0].tolist()
        self._cy = self.centre[:, 1].tolist()
        self._delta = np.empty(2)

    def observe(self, car, wheels_off_road: int) -> np.ndarray:
        """The state vector for ``car`` (a Gymnasium ``Car``) on this track."""
        hull = car.hull
        p = position(hull)
        px = vec_x(p)
        py = vec_y(p)
        theta = body_angle(hull)
        v = linear_velocity(hull)
        # the rays' directions with NumPy's sin and cos (see envs.kernels)
        ang = theta + self._edge_rel
        sn = np.sin(ang)
        cs = np.cos(ang)
        ang = theta + self._obst_rel
        odx = -np.sin(ang)
        ody = np.cos(ang)
        out, i = state_vector(
            px, py, theta, vec_x(v), vec_y(v), angular_velocity(hull),
            joint_angle(car.wheels[0].joint), wheels_off_road, self.idx, self.n, _NEAR, _LOST2,
            self._pcx, self._pcy, self._seg, sn, cs, odx, ody,
            self._tile_ptr, self._tile_obs, self._ocirc, self._osides,
            self._beta_ahead, self._ahead, self._next_dist, self._next_side,
            RAY_RANGE, _MARGIN, _CONE,
        )
        self.idx = i
        delta = self._delta  # np.dot, as the plain formulation (its BLAS may use FMA)
        delta[0] = px - self._cx[i]
        delta[1] = py - self._cy[i]
        v = float(np.dot(delta, self.normal[i])) / (2 * TRACK_WIDTH)
        out[_LATERAL] = min(max(v, -1.0), 1.0)
        return out
