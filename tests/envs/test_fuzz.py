"""Fuzzing the racing env: random parameters in range, random and extreme finite actions (and
a few invalid ones), both observation types and frame skips 1, 2 and 4; every step must keep
the invariants the env's code promises.

10^5 agent steps in all (most on the cheap ``state`` observation), about a minute on one core.
Seeded: a failure names the master seed, the env's arguments, the episode's reset seed and
parameters, the step and the action; ``BOCURRICULUM_FUZZ_SEED=N pytest tests/envs/test_fuzz.py``
replays a seed (or tries another one).
"""

from __future__ import annotations

import math
import os
from collections import Counter

import numpy as np
import pytest

from bocurriculum.envs.car_racing import (
    COLLISION_PENALTY,
    OUT_OF_PLAYFIELD_REWARD,
    STEP_PENALTY,
    CarRacingObstacles,
)
from bocurriculum.envs.obstacles import MIN_GAP
from bocurriculum.envs.params import PARAM_RANGES
from bocurriculum.envs.scripted import TrackFollower
from bocurriculum.envs.track import BORDER_MIN_COUNT, PLAYFIELD

MASTER_SEED = int(os.environ.get("BOCURRICULUM_FUZZ_SEED", "20261216"))

# (obs_type, frame_skip, agent steps): 10^5 agent steps, 1.6 x 10^5 physics steps.
PLAN = [
    ("state", 1, 52_000),
    ("state", 2, 22_000),
    ("state", 4, 11_000),
    ("pixels", 1, 9_000),
    ("pixels", 2, 4_000),
    ("pixels", 4, 2_000),
]
# Constructor arguments of the envs of each plan entry; an episode picks one at random.
ENV_VARIANTS = [
    {},
    {"solid_obstacles": True},
    {"max_steps": 150, "lap_complete_percent": 0.5},
    {"max_steps": 3000, "solid_obstacles": True},
    {"max_steps": 40, "lap_complete_percent": 0.0},  # a "lap" at the first touch of tile 0
]
ENV_WEIGHTS = np.array([0.35, 0.2, 0.2, 0.2, 0.05])
LONG = 3
INFO_KEYS = {
    "tiles_visited", "tiles_total", "obstacles", "collisions", "grass_steps", "steps",
    "lap_complete", "out_of_playfield", "turn_rate", "obstacle_prob",
}
F32_MAX = float(np.finfo(np.float32).max)
F64_MAX = float(np.finfo(np.float64).max)
EXTREMES = np.array([
    1e30, -1e30, F64_MAX, -F64_MAX, F32_MAX, -F32_MAX, 1e300, -1e300, 5e-324, -5e-324,
    0.0, -0.0, 1.0, -1.0, 1.0 + 2e-16, -1.0 - 2e-16, np.nextafter(1.0, 0.0), 1e-30, 2.0, -2.0,
])
STRATEGIES = ("uniform", "wide", "extreme", "log", "driver", "straight")
STRATEGY_WEIGHTS = np.array([0.2, 0.15, 0.15, 0.1, 0.3, 0.1])
BAD_ACTION = r"action must be 3 finite real numbers, shape \(3,\)"


class Fuzzer:
    """One plan entry: its envs, its random stream, and what the run has covered."""

    def __init__(self, obs_type: str, frame_skip: int, index: int):
        self.obs_type, self.frame_skip = obs_type, frame_skip
        self.rng = np.random.default_rng([MASTER_SEED, index])
        self.envs = [
            CarRacingObstacles(obs_type=obs_type, frame_skip=frame_skip, **kw)
            for kw in ENV_VARIANTS
        ]
        self.seen = Counter()
        self.context = ""
        self.step = self.last_action = self.before = None

    def fail(self, what: str):
        where = self.context
        if self.step is not None:
            where += f"\nstep {self.step}, action {self.last_action!r}, info before {self.before}"
        pytest.fail(f"{what}\n{where}\nreplay: BOCURRICULUM_FUZZ_SEED={MASTER_SEED} "
                    f"pytest tests/envs/test_fuzz.py -k '{self.obs_type}-{self.frame_skip}'",
                    pytrace=False)

    # ----------------------------------------------------------------- random inputs
    def episode_params(self) -> dict:
        rng = self.rng
        lo, hi = PARAM_RANGES["turn_rate"]
        turn_rate = float(rng.choice([lo, hi])) if rng.random() < 0.15 else rng.uniform(lo, hi)
        u = rng.random()
        obstacle_prob = (float(rng.choice([0.0, 1.0])) if u < 0.15
                         else rng.uniform(0.0, 0.2) if u < 0.6 else rng.uniform(0.0, 1.0))
        options = {"turn_rate": float(turn_rate), "obstacle_prob": float(obstacle_prob)}
        if rng.random() < 0.1:  # one option only: the other one carries over
            options.pop(str(rng.choice(list(options))))
        return options

    def encode(self, a: np.ndarray):
        """The same action as float64, float32 (where that keeps it finite), list or tuple."""
        k = self.rng.integers(4)
        if k == 1 and np.all(np.abs(a) <= F32_MAX):
            return a.astype(np.float32)
        if k == 2:
            return [float(v) for v in a]
        if k == 3:
            return tuple(float(v) for v in a)
        return a

    def action(self, strategy: str, driver, noise: float):
        rng = self.rng
        if rng.random() < 0.03:  # a stray extreme action in any episode
            return self.encode(rng.choice(EXTREMES, 3))
        if strategy == "uniform":
            return self.encode(rng.uniform([-1, 0, 0], [1, 1, 1]))
        if strategy == "wide":
            return self.encode(rng.uniform(-3, 3, 3))
        if strategy == "extreme":
            return self.encode(rng.choice(EXTREMES, 3))
        if strategy == "log":
            return self.encode(rng.choice([-1.0, 1.0], 3) * 10.0 ** rng.uniform(-300, 300, 3))
        if strategy == "straight":
            return self.encode(np.array([rng.normal(0, 0.01), 1.0, 0.0]))
        a = driver().astype(np.float64) + rng.normal(0, noise, 3)
        if rng.random() < 0.05:
            a *= 10.0 ** rng.uniform(0, 30)
        return self.encode(a)

    def bad_action(self):
        rng = self.rng
        k = rng.integers(5)
        if k == 0:
            a = rng.uniform(-1, 1, 3)
            a[rng.integers(3)] = rng.choice([np.nan, np.inf, -np.inf])
            return a.astype(np.float32) if rng.random() < 0.5 else list(a)
        if k == 1:
            return rng.uniform(-1, 1, int(rng.choice([0, 1, 2, 4, 6])))
        if k == 2:
            return rng.uniform(-1, 1, (1, 3))
        if k == 3:
            return [[0.0, 1.0], 0.5, 0.0]
        return float(rng.uniform(-1, 1))

    # ----------------------------------------------------------------- the checks
    # Written as ``if not ...: self.fail(...)``: messages are only formatted on failure.
    def check_obs(self, env, obs):
        space = env.observation_space
        if not (isinstance(obs, np.ndarray) and obs.dtype == space.dtype
                and obs.shape == space.shape):
            self.fail(f"observation {type(obs).__name__} {getattr(obs, 'dtype', None)} "
                      f"{getattr(obs, 'shape', None)}; expected {space}")
        if self.obs_type == "state":
            if not np.isfinite(obs).all():
                self.fail(f"non-finite state observation {obs}")
            if obs[-1] * 4 not in (0, 1, 2, 3, 4):
                self.fail(f"wheels_off_road field {obs[-1]}: not a count of 4 wheels")
        if not space.contains(obs):
            self.fail(f"observation outside {space}: min {obs.min()}, max {obs.max()}")

    def check_reset(self, env, obs, info, options):
        if set(info) != INFO_KEYS:
            self.fail(f"info keys {sorted(info)}")
        n = info["tiles_total"]
        if not (n == len(env.track) and n >= BORDER_MIN_COUNT + 2):
            self.fail(f"tiles_total {n}, track of {len(env.track)} points")
        if not np.isfinite(env.track.points).all():
            self.fail("non-finite track points")
        # Obstacles start more than MIN_GAP tiles after the start: no collision at reset.
        if (info["steps"], info["grass_steps"], info["collisions"]) != (0, 0, 0) or info[
                "out_of_playfield"]:
            self.fail(f"reset info {info}")
        for name, value in options.items():
            if info[name] != value:
                self.fail(f"info[{name!r}] = {info[name]}; reset set {value}")
        self.check_counts(env, info, None)
        self.check_obs(env, obs)

    def check_counts(self, env, info, prev):
        n, m, visited = info["tiles_total"], info["obstacles"], info["tiles_visited"]
        if not 0 <= visited <= n:
            self.fail(f"tiles_visited {visited} of {n}")
        if not 0 <= info["collisions"] <= m:
            self.fail(f"collisions {info['collisions']} of {m} obstacles")
        # One obstacle per tile at most, none on the first MIN_GAP tiles, more than MIN_GAP
        # apart: at most (n - 1) // (MIN_GAP + 1); none where p = 0.
        if m > (n - 1) // (MIN_GAP + 1) or m != len(env.obstacles):
            self.fail(f"{m} obstacles (env: {len(env.obstacles)}) on {n} tiles")
        if info["obstacle_prob"] == 0 and m:
            self.fail(f"{m} obstacles with obstacle_prob 0")
        if not 0 <= info["grass_steps"] <= info["steps"] <= env.max_steps:
            self.fail(f"grass_steps {info['grass_steps']}, steps {info['steps']}, max_steps "
                      f"{env.max_steps}")
        if info["lap_complete"] and not (visited == n or visited / n > env.lap_complete_percent):
            self.fail(f"lap complete with {visited} of {n} tiles")
        x, y = env.car.hull.position
        if not (math.isfinite(x) and math.isfinite(y)):
            self.fail(f"car at {(x, y)}")
        if info["out_of_playfield"] and not (abs(x) > PLAYFIELD or abs(y) > PLAYFIELD):
            self.fail(f"out_of_playfield with the car at {(x, y)}")
        if prev is None:
            return
        for key in ("tiles_total", "obstacles", "turn_rate", "obstacle_prob"):
            if info[key] != prev[key]:
                self.fail(f"{key} changed within an episode: {prev[key]} -> {info[key]}")
        for key in ("tiles_visited", "collisions", "grass_steps"):
            if info[key] < prev[key]:
                self.fail(f"{key} went down: {prev[key]} -> {info[key]}")

    def check_step(self, env, obs, reward, terminated, truncated, info, prev, paid_tiles):
        """``paid_tiles``: the tiles already rewarded, ``prev``'s except on the first step (the
        tiles the car touches on reset are rewarded on the first step, as in CarRacing)."""
        if set(info) != INFO_KEYS:
            self.fail(f"info keys {sorted(info)}")
        if not (isinstance(terminated, bool) and isinstance(truncated, bool)):
            self.fail(f"terminated {terminated!r}, truncated {truncated!r}")
        if not (isinstance(reward, float) and math.isfinite(reward)):
            self.fail(f"reward {reward!r}")
        self.check_obs(env, obs)
        self.check_counts(env, info, prev)
        k = info["steps"] - prev["steps"]
        done_early = terminated or info["steps"] == env.max_steps
        if not (1 <= k <= self.frame_skip and (k == self.frame_skip or done_early)):
            self.fail(f"{k} physics steps in one agent step (frame_skip {self.frame_skip})")
        d_grass = info["grass_steps"] - prev["grass_steps"]
        if d_grass > k:
            self.fail(f"{d_grass} grass steps in {k} physics steps")
        # The last physics step was a grass step iff all 4 wheels are off the road.
        if self.obs_type == "state" and not (
                d_grass >= 1 if obs[-1] == 1.0 else d_grass <= k - 1):
            self.fail(f"wheels_off_road {obs[-1]} but {d_grass} of {k} steps on grass")
        if terminated and truncated:
            self.fail("terminated and truncated")
        if truncated != (not terminated and info["steps"] >= env.max_steps):
            self.fail(f"truncated {truncated} at step {info['steps']} of {env.max_steps}")
        if terminated != (info["lap_complete"] or info["out_of_playfield"]):
            self.fail(f"terminated {terminated}, lap_complete {info['lap_complete']}, "
                      f"out_of_playfield {info['out_of_playfield']}")
        # Rewards: -0.1 per physics step, +1000/N per new tile, -50 per collision; leaving the
        # playfield replaces that physics step's reward with -100.
        per_tile = 1000.0 / info["tiles_total"]
        d_tiles = info["tiles_visited"] - paid_tiles
        d_coll = info["collisions"] - prev["collisions"]
        if info["out_of_playfield"]:
            low = OUT_OF_PLAYFIELD_REWARD - STEP_PENALTY * (k - 1) - COLLISION_PENALTY * d_coll
            high = OUT_OF_PLAYFIELD_REWARD + per_tile * d_tiles
            if not low - 1e-6 <= reward <= high + 1e-6:
                self.fail(f"reward {reward} on leaving the playfield; expected in [{low}, {high}]")
        else:
            expected = -STEP_PENALTY * k + per_tile * d_tiles - COLLISION_PENALTY * d_coll
            if abs(reward - expected) > 1e-6:
                self.fail(f"reward {reward}; expected {expected}")

    # ----------------------------------------------------------------- the run
    def run(self, budget: int) -> Counter:
        rng, done_steps, episode = self.rng, 0, 0
        while done_steps < budget:
            strategy = str(rng.choice(STRATEGIES, p=STRATEGY_WEIGHTS))
            v = int(rng.choice(len(self.envs), p=ENV_WEIGHTS))
            if strategy == "straight" and rng.random() < 0.7:
                v = LONG  # time to reach the edge of the playfield
            env = self.envs[v]
            options = self.episode_params()
            seed = None if rng.random() < 0.1 else int(rng.integers(2**31))
            noise = float(rng.choice([0.0, 0.05, 0.1, 0.5]))
            self.context = (
                f"master seed {MASTER_SEED}, obs_type {self.obs_type!r}, frame_skip "
                f"{self.frame_skip}, env {ENV_VARIANTS[v]}, episode {episode}: "
                f"reset(seed={seed}, options={options}), strategy {strategy!r}, noise {noise}"
            )
            self.step = None
            obs, info = env.reset(seed=seed, options=options)
            self.check_reset(env, obs, info, options)
            driver = TrackFollower(env, speed=float(rng.uniform(15, 70)),
                                   lateral=float(rng.choice([-3.3, 3.3, rng.uniform(-4, 4)])))
            step = 0
            while done_steps < budget:
                if rng.random() < 0.002:
                    bad = self.bad_action()
                    with pytest.raises(ValueError, match=BAD_ACTION):
                        env.step(bad)
                    if env.steps != info["steps"]:
                        self.fail(f"the refused action {bad!r} moved the env")
                    self.seen["refused"] += 1
                action = self.action(strategy, driver, noise)
                self.step, self.last_action, self.before = step, action, info
                obs, reward, terminated, truncated, new = env.step(action)
                paid = info["tiles_visited"] if step else 0
                self.check_step(env, obs, reward, terminated, truncated, new, info, paid)
                info, step, done_steps = new, step + 1, done_steps + 1
                if terminated or truncated:
                    self.seen["lap" if info["lap_complete"] else "out" if terminated
                              else "truncated"] += 1
                    break
            self.seen["episodes"] += 1
            self.seen["collisions"] += info["collisions"]
            self.seen["grass_steps"] += info["grass_steps"]
            self.seen["obstacles"] += info["obstacles"]
            episode += 1
        self.seen["steps"] = done_steps
        return self.seen


def test_plan_is_at_least_1e5_steps():
    assert sum(n for *_, n in PLAN) >= 100_000
    assert {o for o, *_ in PLAN} == {"state", "pixels"} and {f for _, f, _ in PLAN} == {1, 2, 4}


SEEN: dict[str, Counter] = {}  # what each plan entry's run covered


@pytest.mark.slow
@pytest.mark.parametrize("obs_type, frame_skip, budget", PLAN,
                         ids=[f"{o}-{f}" for o, f, _ in PLAN])
def test_fuzz_env_keeps_its_invariants(obs_type, frame_skip, budget):
    fuzzer = Fuzzer(obs_type, frame_skip, PLAN.index((obs_type, frame_skip, budget)))
    seen = fuzzer.run(budget)
    SEEN[f"{obs_type}-{frame_skip}"] = seen
    assert seen["steps"] == budget
    assert seen["episodes"] >= 3 and seen["refused"] >= 1 and seen["truncated"] >= 1, seen


@pytest.mark.slow
def test_fuzz_reached_every_branch():
    """The fuzzing drove into obstacles, off the playfield, round to the lap check and onto
    the grass, so the checks on those branches ran (holds for the default seed)."""
    if len(SEEN) < len(PLAN):
        pytest.skip("only with the whole fuzzing plan")
    total = sum(SEEN.values(), Counter())
    assert total["steps"] >= 100_000
    for key in ("collisions", "out", "lap", "truncated", "grass_steps", "refused"):
        assert total[key] > 0, (key, SEEN)
    for name, seen in SEEN.items():
        assert seen["grass_steps"] > 0 and seen["obstacles"] > 0, (name, seen)
