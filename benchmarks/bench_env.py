"""Environment throughput and pixel fidelity, side by side in one run.

Prints steps per second on one core for Gymnasium's CarRacing-v3 (stock pygame rendering),
this package's env with pixel observations (its own renderer) and with state observations,
the ratios against CarRacing-v3 measured in the same run, and the mean absolute pixel
difference between CarRacing-v3's frames and ours on obstacle-free tracks (same seeds, same
actions). Rounds are interleaved so that machine noise hits every variant alike.

    python benchmarks/bench_env.py [--steps 600] [--rounds 3] [--seeds 3]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import gymnasium as gym
import numpy as np

import bocurriculum  # noqa: F401
from bocurriculum.envs import ENV_ID
from bocurriculum.envs.scripted import TrackFollower


def driving_actions(seed: int, n: int) -> np.ndarray:
    """Actions of the scripted driver on the obstacle-free track of ``seed`` (replayed on every
    variant, so each sees the same drive; stock and p=0 see the very same trajectory)."""
    env = gym.make(ENV_ID, obs_type="state", obstacle_prob=0.0)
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


VARIANTS = {
    "CarRacing-v3 (stock)": lambda: gym.make("CarRacing-v3"),
    "ours, pixels, p=0.05": lambda: gym.make(ENV_ID, obs_type="pixels"),
    "ours, pixels, p=0": lambda: gym.make(ENV_ID, obs_type="pixels", obstacle_prob=0.0),
    "ours, state, p=0.05": lambda: gym.make(ENV_ID, obs_type="state"),
    "physics only (ours, state, no sensors)": None,
}


def steps_per_second(make, actions: np.ndarray, seed: int) -> float:
    env = make()
    env.reset(seed=seed)
    t0 = time.perf_counter()
    for a in actions:
        if any(env.step(a)[2:4]):
            env.reset(seed=seed)
    dt = time.perf_counter() - t0
    env.close()
    return len(actions) / dt


def physics_only(actions: np.ndarray, seed: int) -> float:
    env = gym.make(ENV_ID, obs_type="state").unwrapped
    env.reset(seed=seed)
    car = env.car
    t0 = time.perf_counter()
    for a in actions:
        car.steer(-float(a[0]))
        car.gas(float(a[1]))
        car.brake(float(a[2]))
        env._physics_step()
    return len(actions) / (time.perf_counter() - t0)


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
    ap.add_argument("--steps", type=int, default=600, help="stock steps per round (ours: x10)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--seeds", type=int, default=3, help="tracks for the pixel difference")
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core
    import torch

    torch.set_num_threads(1)
    seed = 0
    long = driving_actions(seed, args.steps * 10)
    rates: dict[str, list[float]] = {k: [] for k in VARIANTS}
    for _ in range(args.rounds):
        for name, make in VARIANTS.items():
            acts = long[: args.steps] if name.startswith("CarRacing") else long
            rates[name].append(physics_only(acts, seed) if make is None
                               else steps_per_second(make, acts, seed))
    stock = float(np.median(rates["CarRacing-v3 (stock)"]))
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, gymnasium {gym.__version__}; pinned to one core")
    print(f"{'variant':42s} {'steps/s (median)':>18s} {'x stock':>9s}")
    for name, r in rates.items():
        med = float(np.median(r))
        print(f"{name:42s} {med:18,.0f} {med / stock:9.1f}")
    pd = pixel_difference(args.seeds, 400)
    print(f"pixel difference vs CarRacing-v3 (p=0, {pd['frames']} frames, {args.seeds} tracks): "
          f"mean {pd['mean']:.2f} / 255 (R {pd['r']:.2f}, G {pd['g']:.2f}, B {pd['b']:.2f}), "
          f"95th percentile frame {pd['p95_frame']:.2f}")


if __name__ == "__main__":
    main()
