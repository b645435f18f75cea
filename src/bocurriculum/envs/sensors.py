"""The compact state observation (``obs_type="state"``): a float32 vector, each field scaled to
about ``[-1, 1]``, computed from the track geometry (precomputed per episode) with one batch of
NumPy operations and a little plain Python per step.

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


_TWO_PI = 2 * np.pi
_N_EDGE = len(EDGE_RAY_DEG)
_N_OBST = len(OBSTACLE_RAY_DEG)
_N_RAYS = _N_EDGE + _N_OBST
_NEAR = 8  # _locate looks this many tiles either side of the last one
_HALF_PI = np.pi / 2
_CONE = math.radians(max(abs(d) for d in OBSTACLE_RAY_DEG))  # half-angle of the obstacle rays
_MARGIN = 1e-3  # rad and m: what the obstacle rays' reach test leaves to spare
_LOST2 = (3 * TRACK_WIDTH) ** 2


class TrackSensors:
    """Computes the state vector for one track; build a new one per episode.

    What depends only on the car's tile is precomputed per tile, once per episode: the edge
    segments of the window of tiles around it (``WINDOW_BEHIND`` behind to ``WINDOW_AHEAD``
    ahead) as rows of ``(n, J)`` arrays, the obstacles in that window (sides and a bounding
    circle), the next obstacle ahead, the tiles ``AHEAD_TILES`` ahead. ``observe`` then casts
    the edge rays against its tile's row in one batch of NumPy operations, the obstacle rays in
    plain Python against the few obstacle sides within reach, and computes the scalar fields
    with :mod:`math`. Every float is that of the plain formulation (each ray against each
    segment of the window, the same operations on the same operands), so the observation is
    bit-identical to it; ``tests/envs/test_sensors.py`` checks that against a reference
    implementation.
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
        self._ax = window(lx, rx, 0)  # (n, 2 width)
        self._ay = window(ly, ry, 0)
        self._ex = window(lx, rx, 1) - self._ax
        self._ey = window(ly, ry, 1) - self._ay
        self._ney = -self._ey
        # per tile: start x, start y, direction x, direction y, -direction y (row views, made
        # when the car first reaches the tile)
        self._tile_rows = [None] * n
        self._edge_rel = np.radians(EDGE_RAY_DEG)[:, None]  # (rays, 1)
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
        records = [
            (
                float(centres[k, 0]), float(centres[k, 1]), float(radii[k]),
                [tuple(v) for v in np.concatenate([quads[k], oe[k]], axis=1).tolist()],
            )
            for k in range(len(quads))
        ]
        # Obstacle k is in the window of tiles tile_k - WINDOW_AHEAD ... tile_k + WINDOW_BEHIND
        # (mod n); each tile lists its obstacles in ascending k.
        self._tile_obstacles = [[] for _ in range(n)]
        for k, tile in enumerate(self.obstacle_tiles.tolist()):
            for i in {(tile - a) % n for a in range(-WINDOW_BEHIND, WINDOW_AHEAD + 1)}:
                self._tile_obstacles[i].append(records[k])
        # The next obstacle ahead of each tile (not the tile itself) within the lookahead.
        self._next_obstacle = [(1.0, 0.0)] * n
        if len(self.obstacle_tiles):
            ahead_pos = np.where(ahead > 0, ahead, np.iinfo(np.int64).max)
            k = np.argmin(ahead_pos, axis=1)
            dist = ahead[tiles, k]
            within = ahead_pos[tiles, k] <= OBSTACLE_LOOKAHEAD
            self._next_obstacle = [
                (d, s) if w else (1.0, 0.0)
                for d, s, w in zip(
                    (dist / OBSTACLE_LOOKAHEAD).tolist(),
                    self.obstacle_sides[k].tolist(),
                    within.tolist(),
                )
            ]
        # Per-tile scalars as Python floats, and the centre line padded by _NEAR tiles on each
        # side so that the tiles around any tile are one contiguous run.
        self._beta = self.beta.tolist()
        self._cx = self.centre[:, 0].tolist()
        self._cy = self.centre[:, 1].tolist()
        pad = np.arange(-_NEAR, n + _NEAR) % n
        self._pcx = self.centre[pad, 0].tolist()
        self._pcy = self.centre[pad, 1].tolist()
        # beta of tile i + a (mod n) for a in AHEAD_TILES is _beta_ahead[i + a]
        self._beta_ahead = self.beta[np.arange(n + max(AHEAD_TILES)) % n].tolist()
        self._delta = np.empty(2)

    def _locate(self, px: float, py: float) -> int:
        """The tile nearest to ``(px, py)`` among the ``_NEAR`` either side of the last one,
        or over the whole track when that is too far (the car is lost on the grass); the first
        of equally near ones, as ``np.argmin`` would pick."""
        cx, cy = self._pcx, self._pcy
        start = self.idx  # padded index of tile idx - _NEAR
        best, best_d = start, math.inf
        for j in range(start, start + 2 * _NEAR + 1):
            dx = cx[j] - px
            dy = cy[j] - py
            d = dx * dx + dy * dy
            if d < best_d:
                best, best_d = j, d
        if best_d > _LOST2:  # lost (e.g. far on the grass): global search
            pos = np.array([px, py])
            self.idx = int(np.argmin(((self.centre - pos) ** 2).sum(axis=1)))
        else:
            self.idx = (best - _NEAR) % self.n
        return self.idx

    def _obstacle_rays(self, near: list, px: float, py: float, theta: float) -> list:
        """Distance along each obstacle ray to the nearest side of the obstacles ``near``
        (``RAY_RANGE`` if none is hit within it), with the same float operations as the edge
        rays, in plain Python (at most a few sides are in reach). An obstacle whose bounding
        circle lies beyond the range, or outside the rays' cone, by more than ``_MARGIN`` (far
        more than any rounding error) cannot be hit, and is skipped."""
        best = [RAY_RANGE] * _N_OBST
        if not near:
            return best
        dirs = None
        for ocx, ocy, radius, sides in near:
            cx = ocx - px
            cy = ocy - py
            dist = math.hypot(cx, cy)
            if dist - radius > RAY_RANGE + _MARGIN:
                continue
            if dist > radius + _MARGIN:
                # angle between the heading, (-sin theta, cos theta), and the centre
                off = (math.atan2(cy, cx) - theta - _HALF_PI + math.pi) % _TWO_PI - math.pi
                if abs(off) > _CONE + math.asin(radius / dist) + _MARGIN:
                    continue
            if dirs is None:
                ang = theta + self._obst_rel
                dirs = list(zip((-np.sin(ang)).tolist(), np.cos(ang).tolist()))
            for sx, sy, ex, ey in sides:
                ax = sx - px
                ay = sy - py
                tnum = ax * ey - ay * ex
                for k, (dx, dy) in enumerate(dirs):
                    den = dx * ey - dy * ex
                    if den == 0:  # parallel: t and u are infinite or nan, never a hit
                        continue
                    t = tnum / den
                    if t > 0 and t < best[k]:
                        u = (ax * dy - ay * dx) / den
                        if u >= 0 and u <= 1:
                            best[k] = t
        return best

    def observe(self, car, wheels_off_road: int) -> np.ndarray:
        """The state vector for ``car`` (a Gymnasium ``Car``) on this track."""
        hull = car.hull
        p = position(hull)
        px = vec_x(p)
        py = vec_y(p)
        theta = body_angle(hull)
        i = self._locate(px, py)

        # Edge rays against the window's edges, in one batch. The plain formulation: ray
        # direction d = (-sin a, cos a), segment start s and direction e, a = s - car;
        # den = dx ey - dy ex, t = (ax ey - ay ex) / den along the ray, u = (ax dy - ay dx) /
        # den along the segment; a hit is t > 0 and 0 <= u <= 1. The same floats come from
        # sin a = sn, cos a = cs and nay = car_y - s_y = -ay (IEEE products and quotients are
        # sign-symmetric): dx ey = sn (-ey), ay dx = nay sn, ay ex = -(nay ex). (A zero may
        # change sign, which changes neither a hit nor its t.)
        ang = theta + self._edge_rel
        sn = np.sin(ang)
        cs = np.cos(ang)
        rows = self._tile_rows[i]
        if rows is None:
            rows = self._tile_rows[i] = (self._ax[i], self._ay[i], self._ex[i], self._ey[i],
                                         self._ney[i])
        sx, sy, ex, ey, ney = rows
        ax = sx - px
        nay = py - sy
        den = sn * ney - cs * ex
        tnum = ax * ey + nay * ex
        unum = ax * cs - nay * sn
        if den.all():
            t = tnum / den
            u = unum / den
        else:  # a ray parallel to a segment: t and u infinite or nan there, never a hit
            with np.errstate(divide="ignore", invalid="ignore"):
                t = tnum / den
                u = unum / den
        # 0 <= u <= 1 as u * u <= u: the same for every finite u and nan; u = +inf (den = 0)
        # can only add t = +inf, which never changes the minimum (at most RAY_RANGE)
        valid = t > 0
        valid &= u * u <= u
        edge = np.where(valid, t, RAY_RANGE).min(axis=1).tolist()

        obst = self._obstacle_rays(self._tile_obstacles[i], px, py, theta)

        v = linear_velocity(hull)
        vx = vec_x(v)
        vy = vec_y(v)
        st, ct = math.sin(theta), math.cos(theta)
        forward = -st * vx + ct * vy
        sideways = ct * vx + st * vy
        pi = math.pi
        beta = self._beta
        heading_err = (beta[i] - theta + pi) % _TWO_PI - pi
        delta = self._delta  # np.dot, as the plain formulation (its BLAS may use FMA)
        delta[0] = px - self._cx[i]
        delta[1] = py - self._cy[i]
        lateral = float(np.dot(delta, self.normal[i]))
        ahead = self._beta_ahead
        b0, b1, b2, b3, b4 = (ahead[i + _A0], ahead[i + _A1], ahead[i + _A2], ahead[i + _A3],
                              ahead[i + _A4])
        next_dist, next_side = self._next_obstacle[i]
        # The fields in order, as float64, clipped to [-1, 1] where they can leave it (the
        # same as clipping the float32 vector: rounding is monotone and +-1 are exact).
        e0, e1, e2, e3, e4, e5, e6, e7, e8 = edge
        o0, o1, o2, o3, o4 = obst
        v = forward / 100.0
        forward = min(max(v, -1.0), 1.0)
        v = sideways / 20.0
        sideways = min(max(v, -1.0), 1.0)
        v = angular_velocity(hull) / 5.0
        spin = min(max(v, -1.0), 1.0)
        v = joint_angle(car.wheels[0].joint) / 0.42
        steering = min(max(v, -1.0), 1.0)
        v = lateral / (2 * TRACK_WIDTH)
        lateral = min(max(v, -1.0), 1.0)
        # rays: at most RAY_RANGE (so at most 1) except for an edge ray that validly hits
        # every segment (never, but cheap to handle)
        return np.array(
            [
                e0 / RAY_RANGE if e0 < RAY_RANGE else 1.0,
                e1 / RAY_RANGE if e1 < RAY_RANGE else 1.0,
                e2 / RAY_RANGE if e2 < RAY_RANGE else 1.0,
                e3 / RAY_RANGE if e3 < RAY_RANGE else 1.0,
                e4 / RAY_RANGE if e4 < RAY_RANGE else 1.0,
                e5 / RAY_RANGE if e5 < RAY_RANGE else 1.0,
                e6 / RAY_RANGE if e6 < RAY_RANGE else 1.0,
                e7 / RAY_RANGE if e7 < RAY_RANGE else 1.0,
                e8 / RAY_RANGE if e8 < RAY_RANGE else 1.0,
                o0 / RAY_RANGE,
                o1 / RAY_RANGE,
                o2 / RAY_RANGE,
                o3 / RAY_RANGE,
                o4 / RAY_RANGE,
                forward,
                sideways,
                spin,
                steering,
                heading_err / pi,
                lateral,
                ((b0 - theta + pi) % _TWO_PI - pi) / pi,
                ((b1 - theta + pi) % _TWO_PI - pi) / pi,
                ((b2 - theta + pi) % _TWO_PI - pi) / pi,
                ((b3 - theta + pi) % _TWO_PI - pi) / pi,
                ((b4 - theta + pi) % _TWO_PI - pi) / pi,
                next_dist,
                next_side,
                min(max(wheels_off_road / 4.0, 0.0), 1.0),
            ],
            dtype=np.float32,
        )
