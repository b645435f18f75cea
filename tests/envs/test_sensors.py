"""The state observation (``TrackSensors``) against a plain reference implementation.

``ReferenceSensors`` below is the straightforward formulation: every step it gathers the edge
segments of the window of tiles around the car and the sides of the obstacles in it, and casts
each ray against each of them. ``TrackSensors`` precomputes all of that per episode; its
observations must be bit-identical to the reference's, over many tracks (turn rates, obstacle
densities) and car states (on the road, on the grass, lost far away, every heading, speeds,
skids), and along real drives.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import bocurriculum  # noqa: F401
from bocurriculum.envs import ENV_ID
from bocurriculum.envs.scripted import TrackFollower
from bocurriculum.envs.sensors import (
    AHEAD_TILES,
    EDGE_RAY_DEG,
    OBSTACLE_LOOKAHEAD,
    OBSTACLE_RAY_DEG,
    RAY_RANGE,
    STATE_SIZE,
    WINDOW_AHEAD,
    WINDOW_BEHIND,
    TrackSensors,
)
from bocurriculum.envs.track import TRACK_WIDTH

# ---------------------------------------------------------------------- the reference


def _wrap(angle):
    return (angle + np.pi) % (2 * np.pi) - np.pi


def _ray_hits(origin, dirs, seg_a, seg_b) -> np.ndarray:
    """Distance along each ray (``dirs``: (K, 2) unit vectors) to the nearest of the segments
    ``seg_a -> seg_b`` ((J, 2) each); ``RAY_RANGE`` where none is hit within range."""
    if len(seg_a) == 0:
        return np.full(len(dirs), RAY_RANGE)
    e = seg_b - seg_a
    ao = seg_a - origin
    den = dirs[:, None, 0] * e[None, :, 1] - dirs[:, None, 1] * e[None, :, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (ao[None, :, 0] * e[None, :, 1] - ao[None, :, 1] * e[None, :, 0]) / den
        u = (ao[None, :, 0] * dirs[:, None, 1] - ao[None, :, 1] * dirs[:, None, 0]) / den
    valid = (t > 0) & (u >= 0) & (u <= 1)
    t = np.where(valid, t, RAY_RANGE)
    return np.minimum(t.min(axis=1), RAY_RANGE)


class ReferenceSensors:
    """The state vector, computed from scratch every step (see the module docstring)."""

    def __init__(self, track, obstacles, obstacle_quads):
        pts = track.points
        self.n = len(pts)
        self.centre = pts[:, 2:4].copy()
        self.beta = pts[:, 1].copy()
        self.normal = np.stack([np.cos(self.beta), np.sin(self.beta)], axis=1)
        self.left = self.centre - TRACK_WIDTH * self.normal
        self.right = self.centre + TRACK_WIDTH * self.normal
        self.obstacle_tiles = np.array([o.tile for o in obstacles], dtype=np.int64)
        self.obstacle_sides = np.array([o.side for o in obstacles], dtype=np.float32)
        quads = np.asarray(obstacle_quads, dtype=np.float64).reshape(-1, 4, 2)
        self.obstacle_a = quads
        self.obstacle_b = np.roll(quads, -1, axis=1)
        self.idx = 0

    def _locate(self, pos):
        cand = (self.idx + np.arange(-8, 9)) % self.n
        d2 = ((self.centre[cand] - pos) ** 2).sum(axis=1)
        best = int(np.argmin(d2))
        if d2[best] > (3 * TRACK_WIDTH) ** 2:
            self.idx = int(np.argmin(((self.centre - pos) ** 2).sum(axis=1)))
        else:
            self.idx = int(cand[best])
        return self.idx

    def observe(self, car, wheels_off_road):
        hull = car.hull
        pos = np.array(hull.position, dtype=np.float64)
        theta = hull.angle
        i = self._locate(pos)
        w = (i + np.arange(-WINDOW_BEHIND, WINDOW_AHEAD + 1)) % self.n
        wp = (w - 1) % self.n
        seg_a = np.concatenate([self.left[wp], self.right[wp]])
        seg_b = np.concatenate([self.left[w], self.right[w]])
        ang = theta + np.radians(EDGE_RAY_DEG)
        edge = _ray_hits(pos, np.stack([-np.sin(ang), np.cos(ang)], axis=1), seg_a, seg_b)
        if len(self.obstacle_tiles):
            ahead_tiles = (self.obstacle_tiles - i) % self.n
            near = (ahead_tiles <= WINDOW_AHEAD) | (ahead_tiles >= self.n - WINDOW_BEHIND)
            oa = self.obstacle_a[near].reshape(-1, 2)
            ob = self.obstacle_b[near].reshape(-1, 2)
        else:
            ahead_tiles = None
            oa = ob = np.empty((0, 2))
        ang = theta + np.radians(OBSTACLE_RAY_DEG)
        obst = _ray_hits(pos, np.stack([-np.sin(ang), np.cos(ang)], axis=1), oa, ob)
        vx, vy = hull.linearVelocity
        st, ct = math.sin(theta), math.cos(theta)
        forward = -st * vx + ct * vy
        sideways = ct * vx + st * vy
        heading_err = _wrap(self.beta[i] - theta)
        lateral = float(np.dot(pos - self.centre[i], self.normal[i]))
        ahead = _wrap(self.beta[(i + np.asarray(AHEAD_TILES)) % self.n] - theta)
        if ahead_tiles is not None and (ahead_tiles[ahead_tiles > 0] <= OBSTACLE_LOOKAHEAD).any():
            k = int(np.argmin(np.where(ahead_tiles > 0, ahead_tiles, self.n)))
            next_dist, next_side = ahead_tiles[k] / OBSTACLE_LOOKAHEAD, self.obstacle_sides[k]
        else:
            next_dist, next_side = 1.0, 0.0
        ne, no = len(EDGE_RAY_DEG), len(OBSTACLE_RAY_DEG)
        obs = np.empty(STATE_SIZE, dtype=np.float32)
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


# ---------------------------------------------------------------------- helpers


def _pair(env):
    """(ours, reference) sensors for the env's current episode."""
    u = env.unwrapped
    quads = [p for p, c in zip(u.scene_polygons, u.scene_colors) if tuple(c) == (235, 80, 80)]
    assert len(quads) == len(u.obstacles)
    args = (u.track, u.obstacles, [q.tolist() for q in quads])
    return TrackSensors(*args), ReferenceSensors(*args)


def _same(a: np.ndarray, b: np.ndarray, what: str) -> None:
    assert a.dtype == b.dtype == np.float32 and a.shape == b.shape == (STATE_SIZE,)
    diff = np.flatnonzero(a.view(np.uint32) != b.view(np.uint32))
    assert len(diff) == 0, f"{what}: fields {diff.tolist()} differ: {a[diff]} vs {b[diff]}"


# ---------------------------------------------------------------------- tests


@pytest.mark.parametrize("chunk", range(4))
def test_bit_identical_to_the_reference_over_random_tracks_and_states(chunk):
    rng = np.random.default_rng([20261216, chunk])
    env = gym.make(ENV_ID, obs_type="state")
    u = env.unwrapped
    checked = lost = 0
    for episode in range(6):
        p = float(rng.choice([0.0, 0.05, 0.2, 1.0]))
        kappa = float(rng.uniform(0.05, 1.0))
        env.reset(seed=int(rng.integers(2**31)), options={"turn_rate": kappa, "obstacle_prob": p})
        ours, ref = _pair(env)
        n = len(u.track)
        hull, car = u.car.hull, u.car
        tile = 0
        for step in range(250):
            r = rng.random()
            if r < 0.03:  # somewhere far away: the global search
                pos = rng.uniform(-330, 330, 2)
                lost += 1
            else:  # a random walk along the track, on the road or off it
                tile = (tile + int(rng.integers(-3, 9))) % n
                if rng.random() < 0.02:
                    tile = int(rng.integers(n))  # a jump (the local search may then fail)
                c = u.track.points[tile, 2:4]
                pos = c + rng.normal(0, TRACK_WIDTH * rng.choice([0.3, 1.0, 2.5]), 2)
            hull.position = tuple(pos.tolist())
            if rng.random() < 0.05:  # exactly on a centre point or a road edge corner
                hull.position = tuple(ours.left[tile].tolist())
            beta = u.track.points[tile, 1]
            hull.angle = float(
                rng.choice([beta, beta + math.pi, rng.uniform(-20, 20), 0.0, math.pi / 2])
                + (rng.normal(0, 0.3) if rng.random() < 0.5 else 0.0)
            )
            hull.linearVelocity = tuple(rng.normal(0, 40, 2).tolist())
            hull.angularVelocity = float(rng.normal(0, 4))
            off = int(rng.integers(5))
            a = ours.observe(car, off)
            b = ref.observe(car, off)
            assert ours.idx == ref.idx
            _same(a, b, f"chunk {chunk} episode {episode} (p={p}, kappa={kappa}) step {step}")
            checked += 1
    assert checked == 6 * 250 and lost > 10


def test_bit_identical_to_the_reference_along_drives():
    """Real driving, through obstacles (the obstacle rays and next-obstacle fields at work)."""
    for seed, p, lateral in ((2, 0.2, 3.3), (5, 0.13, -3.3), (8, 0.0, 0.0)):
        env = gym.make(ENV_ID, obs_type="state", obstacle_prob=p)
        env.reset(seed=seed)
        ours, ref = _pair(env)
        u = env.unwrapped
        driver = TrackFollower(env, speed=35.0, lateral=lateral)
        seen_obstacle = False
        for step in range(600):
            obs, *_, term, trunc, _ = env.step(driver())
            w = u._wheels_on_road
            off = sum(1 for c in w if not c)
            a, b = ours.observe(u.car, off), ref.observe(u.car, off)
            _same(a, b, f"seed {seed} step {step}")
            _same(obs, b, f"env observation, seed {seed} step {step}")
            seen_obstacle |= bool(b[9:14].min() < 1.0)
            if term or trunc:
                break
        assert seen_obstacle == (p > 0)


def test_no_obstacles_and_wrap_around_the_start():
    env = gym.make(ENV_ID, obs_type="state", obstacle_prob=0.0)
    env.reset(seed=3)
    ours, ref = _pair(env)
    u = env.unwrapped
    n = len(u.track)
    for tile in [n - 3, n - 1, 0, 1, 2, 5, n - 8]:  # windows that wrap past tile 0
        u.car.hull.position = tuple(u.track.points[tile, 2:4].tolist())
        u.car.hull.angle = float(u.track.points[tile, 1])
        _same(ours.observe(u.car, 0), ref.observe(u.car, 0), f"tile {tile}")
        assert ours.idx == ref.idx


def test_rays_parallel_to_the_edges():
    """A square track whose edges are exactly axis-parallel, and a car heading exactly along
    them: some rays are parallel to some segments (zero denominators), which must count as no
    hit, as in the reference, and must not raise."""
    import Box2D

    from bocurriculum.envs.car_physics import FastCar
    from bocurriculum.envs.track import Track

    side = 40  # points per side, 5 m apart
    rows = []
    for k, (beta, x0, y0, dx, dy) in enumerate((
        (0.0, 100.0, -100.0, 0.0, 5.0),  # up the right side: direction (-sin 0, cos 0)
        (math.pi / 2, 100.0, 100.0, -5.0, 0.0),  # left along the top
        (math.pi, -100.0, 100.0, 0.0, -5.0),  # down the left side
        (-math.pi / 2, -100.0, -100.0, 5.0, 0.0),  # right along the bottom
    )):
        for j in range(side):
            rows.append((k * math.pi / 2, beta, x0 + j * dx, y0 + j * dy))
    track = Track(points=np.array(rows), border=np.zeros(len(rows), bool), turn_rate=0.0)
    ours, ref = TrackSensors(track, [], []), ReferenceSensors(track, [], [])
    world = Box2D.b2World((0, 0))
    for x, y, angle in ((100.0, -20.0, 0.0), (100.0, 37.5, 0.0), (-100.0, 50.0, math.pi),
                        (0.0, 100.0, math.pi / 2), (30.0, -100.0, -math.pi / 2),
                        (103.0, 0.0, 0.0)):
        car = FastCar(world, angle, x, y)
        _same(ours.observe(car, 0), ref.observe(car, 0), f"car at {(x, y, angle)}")
        car.destroy()
