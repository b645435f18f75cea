"""Environment throughput against the stock physics floor, and pixel fidelity, in one run.

Prints, side by side and in physics steps per second of CPU time on one core:

* Gymnasium's ``CarRacing-v3`` as it comes (physics + pygame rendering);
* the **floor**: ``CarRacing-v3`` with its drawing stubbed out (``_render`` returns a blank
  frame), i.e. its physics, contacts and reward alone;
* this package's env (``p = 0.05``): state observations with frame skip 1 and 4, pixel
  observations with frame skip 1;

with each one's ratio to the floor (the median over rounds of its rate over the floor's rate in
the same round; steps/s are medians too), then the mean absolute pixel
difference between ``CarRacing-v3``'s frames and ours on obstacle-free tracks (same seeds,
same actions), then the goals of issue 10 as PASS/FAIL lines. Rounds are interleaved so that
machine noise hits every variant alike; the median round counts. Every variant replays the
same scripted drive (a pure-pursuit driver on seed 0's track, recorded once per frame skip);
episode ends and resets happen inside the timed loop, as in training.

``--before`` adds the state env as it was before issue 10's speed-ups (Gymnasium's own
``Car.step`` and the straightforward sensors of ``tests/envs/test_sensors.py``).

    python benchmarks/bench_env.py [--rounds 7] [--steps 3000] [--stock-steps 200] [--before]
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np

from bocurriculum import numerics

numerics.apply()  # the pins before the env's Numba kernels load
from bocurriculum.envs import ENV_ID  # registers the env
from bocurriculum.envs.scripted import TrackFollower

SEED = 0
GOALS = (  # (variant, minimum ratio to the floor)
    ("ours, state, frame_skip 1", 0.8),
    ("ours, state, frame_skip 4", 0.9),
    ("ours, pixels, frame_skip 1", 0.5),
)


def driving_actions(seed: int, n: int, frame_skip: int = 1) -> np.ndarray:
    """``n`` actions of the scripted driver on the obstacle-free track of ``seed`` with
    ``frame_skip``, replayed on every variant, so each sees the same drive (stock, the floor
    and ours with non-solid obstacles see the very same trajectory)."""
    env = gym.make(ENV_ID, obs_type="state", obstacle_prob=0.0, frame_skip=frame_skip)
    env.reset(seed=seed)
    driver = TrackFollower(env, speed=40.0)
    out = []
    for _ in range(n):
        a = driver()
        out.append(a)
        if any(env.step(a)[2:4]):
            env.reset(seed=seed)
            driver.reset()
    return np.array(out, dtype=np.float32)


def make_floor():
    """``CarRacing-v3`` without its drawing: physics, contacts and reward as stock."""
    env = gym.make("CarRacing-v3")
    blank = np.zeros((96, 96, 3), dtype=np.uint8)
    env.unwrapped._render = lambda *args, **kwargs: blank
    return env


def make_before(frame_skip: int):
    """Our state env with Gymnasium's ``Car`` and the reference sensors (before issue 10)."""
    from gymnasium.envs.box2d.car_dynamics import Car

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "envs"))
    from test_sensors import ReferenceSensors

    from bocurriculum.envs.car_racing import CarRacingObstacles

    class Before(CarRacingObstacles):
        car_class = Car

        def _build(self, track):
            super()._build(track)
            obstacle_quads = [
                p for p, c in zip(self.scene_polygons, self.scene_colors)
                if tuple(c) == (235, 80, 80)
            ]
            self._sensors = ReferenceSensors(track, self.obstacles, obstacle_quads)

    return Before(obs_type="state", frame_skip=frame_skip)


def variants(before: bool) -> dict:
    """name -> (constructor, frame skip)."""
    out = {
        "CarRacing-v3 (stock, pygame)": (lambda: gym.make("CarRacing-v3"), 1),
        "floor (CarRacing-v3, drawing off)": (make_floor, 1),
        "ours, state, frame_skip 1": (lambda: gym.make(ENV_ID, obs_type="state"), 1),
        "ours, state, frame_skip 4": (
            lambda: gym.make(ENV_ID, obs_type="state", frame_skip=4), 4),
        "ours, pixels, frame_skip 1": (lambda: gym.make(ENV_ID, obs_type="pixels"), 1),
    }
    if before:
        out["before: state, frame_skip 1"] = (lambda: make_before(1), 1)
        out["before: state, frame_skip 4"] = (lambda: make_before(4), 4)
    return out


def physics_steps_per_second(env, actions: np.ndarray, frame_skip: int) -> float:
    """Physics steps per second of CPU time along ``actions`` (resets included)."""
    env.reset(seed=SEED)
    done = 0  # physics steps of the episodes finished so far
    info: dict = {}
    t0 = time.process_time()
    for a in actions:
        _, _, term, trunc, info = env.step(a)
        if term or trunc:
            done += info.get("steps", 0)
            info = {}
            env.reset(seed=SEED)
    dt = time.process_time() - t0
    if "steps" not in info and done == 0:  # stock: one physics step per step
        return len(actions) / dt
    return (done + info.get("steps", 0)) / dt


def reset_seconds(env, seeds: range) -> float:
    """CPU seconds per ``reset`` onto a new track (the track, its bodies, the sensors or the
    renderer's scene, and CarRacing's first physics step)."""
    t0 = time.process_time()
    for seed in seeds:
        env.reset(seed=seed)
    return (time.process_time() - t0) / len(seeds)


def pixel_difference(seeds: int, steps: int) -> dict[str, float]:
    diffs, per_channel = [], []
    for seed in range(seeds):
        actions = driving_actions(seed, steps)
        ref = gym.make("CarRacing-v3")
        ours = gym.make(ENV_ID, obs_type="pixels", obstacle_prob=0.0)
        o1, _ = ref.reset(seed=seed)
        o2, _ = ours.reset(seed=seed)
        for a in actions:
            d = np.abs(o1.astype(np.int16) - o2.astype(np.int16))
            diffs.append(d.mean())
            per_channel.append(d.reshape(-1, 3).mean(0))
            r1 = ref.step(a)
            r2 = ours.step(a)
            o1, o2 = r1[0], r2[0]
            if any(r1[2:4]):
                break
    pc = np.mean(per_channel, axis=0)
    return {"mean": float(np.mean(diffs)), "p95_frame": float(np.percentile(diffs, 95)),
            "r": float(pc[0]), "g": float(pc[1]), "b": float(pc[2]), "frames": len(diffs)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--steps", type=int, default=3000, help="physics steps per round and variant")
    ap.add_argument("--stock-steps", type=int, default=200,
                    help="physics steps per round of stock CarRacing-v3 (slow)")
    ap.add_argument("--seeds", type=int, default=3, help="tracks for the pixel difference")
    ap.add_argument("--resets", type=int, default=10, help="resets per round and variant")
    ap.add_argument("--before", action="store_true",
                    help="also time the state env as it was before issue 10")
    args = ap.parse_args()
    warnings.filterwarnings("ignore", module="gymnasium")
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core
    import cv2

    cv2.setNumThreads(1)
    t_start = time.perf_counter()
    drives = {fs: driving_actions(SEED, args.steps // fs, fs) for fs in (1, 4)}
    table = variants(args.before)
    envs = {name: (make(), fs) for name, (make, fs) in table.items()}
    rates: dict[str, list[float]] = {name: [] for name in table}
    reset_names = [n for n in table if not n.startswith("CarRacing-v3 (stock")]
    resets: dict[str, list[float]] = {name: [] for name in reset_names}
    for r in range(args.rounds):
        for name, (env, fs) in envs.items():
            acts = drives[fs]
            if name.startswith("CarRacing"):
                acts = acts[: args.stock_steps]
            rates[name].append(physics_steps_per_second(env, acts, fs))
        seeds = range(100 + r * args.resets, 100 + (r + 1) * args.resets)  # new tracks
        for name in reset_names:
            resets[name].append(reset_seconds(envs[name][0], seeds))
    floor_name = "floor (CarRacing-v3, drawing off)"
    med = {name: float(np.median(r)) for name, r in rates.items()}
    # ratios per round (each variant against the floor of the same round), then the median
    ratio = {name: np.array(r) / np.array(rates[floor_name]) for name, r in rates.items()}
    stock = med["CarRacing-v3 (stock, pygame)"]
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, gymnasium {gym.__version__}, numpy "
          f"{np.__version__}; pinned to one core, CPU time; {args.rounds} interleaved rounds "
          f"of {args.steps} physics steps ({args.stock_steps} for stock)")
    print(f"{'variant':36s} {'physics steps/s':>16s} {'x floor':>8s} {'x stock':>8s} "
          f"{'x floor, rounds':>16s}")
    for name in rates:
        q = ratio[name]
        print(f"{name:36s} {med[name]:16,.0f} {np.median(q):8.2f} "
              f"{med[name] / stock:8.1f}   {q.min():.2f}-{q.max():.2f}")
    floor_reset = np.array(resets[floor_name])
    print(f"reset onto a new track ({args.resets} seeds per round; ms of CPU, median; x floor: "
          "the floor's time over ours, per round):")
    for name in reset_names:
        q = floor_reset / np.array(resets[name])
        print(f"  {name:34s} {np.median(resets[name]) * 1e3:6.2f} ms {np.median(q):6.2f}x")
    pd = pixel_difference(args.seeds, 400)
    print(f"pixel difference vs CarRacing-v3 (p=0, {pd['frames']} frames, {args.seeds} tracks): "
          f"mean {pd['mean']:.2f} / 255 (R {pd['r']:.2f}, G {pd['g']:.2f}, B {pd['b']:.2f}), "
          f"95th percentile frame {pd['p95_frame']:.2f}")
    for name, goal in GOALS:
        q = float(np.median(ratio[name]))
        print(f"{'PASS' if q >= goal else 'FAIL'}: {name} >= {goal}x floor ({q:.2f}x)")
    print(f"({time.perf_counter() - t_start:.0f} s)")


if __name__ == "__main__":
    main()
