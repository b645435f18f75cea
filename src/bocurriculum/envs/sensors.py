"""The compact state observation (``obs_type="state"``): a float32 vector, each field scaled to
about ``[-1, 1]``, computed from the track geometry with a few small NumPy operations per step.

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

from bocurriculum.envs.obstacles import Obstacle
from bocurriculum.envs.track import TRACK_WIDTH, Track

EDGE_RAY_DEG = (-90, -60, -30, -15, 0, 15, 30, 60, 90)
OBSTACLE_RAY_DEG = (-30, -15, 0, 15, 30)
AHEAD_TILES = (3, 6, 10, 15, 25)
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


def _wrap(angle):
    return (angle + np.pi) % (2 * np.pi) - np.pi


def _ray_hits(origin, dirs, seg_a, seg_b) -> np.ndarray:
    """Distance along each ray (``dirs``: (K, 2) unit vectors) to the nearest of the segments
    ``seg_a -> seg_b`` ((J, 2) each); ``RAY_RANGE`` where none is hit within range."""
    if len(seg_a) == 0:
        return np.full(len(dirs), RAY_RANGE)
    e = seg_b - seg_a  # (J, 2)
    ao = seg_a - origin  # (J, 2)
    den = dirs[:, None, 0] * e[None, :, 1] - dirs[:, None, 1] * e[None, :, 0]  # (K, J)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (ao[None, :, 0] * e[None, :, 1] - ao[None, :, 1] * e[None, :, 0]) / den
        u = (ao[None, :, 0] * dirs[:, None, 1] - ao[None, :, 1] * dirs[:, None, 0]) / den
    valid = (t > 0) & (u >= 0) & (u <= 1)
    t = np.where(valid, t, RAY_RANGE)
    return np.minimum(t.min(axis=1), RAY_RANGE)


class TrackSensors:
    """Computes the state vector for one track; build a new one per episode."""

    def __init__(self, track: Track, obstacles: list[Obstacle], obstacle_quads: list):
        pts = track.points
        self.n = len(pts)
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
        self._edge_rel = np.radians(EDGE_RAY_DEG)
        self._obst_rel = np.radians(OBSTACLE_RAY_DEG)
        self._ahead = np.asarray(AHEAD_TILES)
        self._window = np.arange(-WINDOW_BEHIND, WINDOW_AHEAD + 1)
        self._near = np.arange(-8, 9)

    def _locate(self, pos: np.ndarray) -> int:
        cand = (self.idx + self._near) % self.n
        d2 = ((self.centre[cand] - pos) ** 2).sum(axis=1)
        best = int(np.argmin(d2))
        if d2[best] > (3 * TRACK_WIDTH) ** 2:  # lost (e.g. far on the grass): global search
            self.idx = int(np.argmin(((self.centre - pos) ** 2).sum(axis=1)))
        else:
            self.idx = int(cand[best])
        return self.idx

    def observe(self, car, wheels_off_road: int) -> np.ndarray:
        """The state vector for ``car`` (a Gymnasium ``Car``) on this track."""
        hull = car.hull
        pos = np.array(hull.position, dtype=np.float64)
        theta = hull.angle
        i = self._locate(pos)
        # Edge segments of the tiles around the car: tile j spans points j-1 -> j.
        w = (i + self._window) % self.n
        wp = (w - 1) % self.n
        seg_a = np.concatenate([self.left[wp], self.right[wp]])
        seg_b = np.concatenate([self.left[w], self.right[w]])
        ang = theta + self._edge_rel
        edge = _ray_hits(pos, np.stack([-np.sin(ang), np.cos(ang)], axis=1), seg_a, seg_b)

        ahead_tiles = (self.obstacle_tiles - i) % self.n if len(self.obstacle_tiles) else None
        if ahead_tiles is not None:
            near = (ahead_tiles <= WINDOW_AHEAD) | (ahead_tiles >= self.n - WINDOW_BEHIND)
            oa = self.obstacle_a[near].reshape(-1, 2)
            ob = self.obstacle_b[near].reshape(-1, 2)
        else:
            oa = ob = np.empty((0, 2))
        ang = theta + self._obst_rel
        obst = _ray_hits(pos, np.stack([-np.sin(ang), np.cos(ang)], axis=1), oa, ob)

        vx, vy = hull.linearVelocity
        st, ct = math.sin(theta), math.cos(theta)
        forward = -st * vx + ct * vy
        sideways = ct * vx + st * vy
        heading_err = _wrap(self.beta[i] - theta)
        lateral = float(np.dot(pos - self.centre[i], self.normal[i]))
        ahead = _wrap(self.beta[(i + self._ahead) % self.n] - theta)
        if ahead_tiles is not None and (ahead_tiles[ahead_tiles > 0] <= OBSTACLE_LOOKAHEAD).any():
            k = int(np.argmin(np.where(ahead_tiles > 0, ahead_tiles, self.n)))
            next_dist, next_side = ahead_tiles[k] / OBSTACLE_LOOKAHEAD, self.obstacle_sides[k]
        else:
            next_dist, next_side = 1.0, 0.0
        obs = np.empty(STATE_SIZE, dtype=np.float32)
        ne, no = len(EDGE_RAY_DEG), len(OBSTACLE_RAY_DEG)
        obs[:ne] = edge / RAY_RANGE
        obs[ne : ne + no] = obst / RAY_RANGE
        k = ne + no
        obs[k : k + 6] = (
            forward / 100.0,
            sideways / 20.0,
            hull.angularVelocity / 5.0,
            car.wheels[0].joint.angle / 0.42,
            heading_err / np.pi,
            lateral / (2 * TRACK_WIDTH),
        )
        obs[k + 6 : k + 6 + len(AHEAD_TILES)] = ahead / np.pi
        obs[-3:] = (next_dist, next_side, wheels_off_road / 4.0)
        return np.clip(obs, -1.0, 1.0, out=obs)
