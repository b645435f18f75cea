"""A SHA-256 digest of every observation and reward along fixed drives, to show that a change
to the env (sensors, physics, renderer) leaves its trajectories bit-identical: run it at two
commits and compare the lines.

Drives: five settings (turn rate, obstacle probability, solid or sensor obstacles, frame skip
1, 2 or 4), three episodes each on seeds 0-2, up to 400 agent steps; the scripted pure-pursuit
driver (``envs.scripted.TrackFollower``) with every 7th action, and all of episode 1's,
random from a seeded generator.

    python benchmarks/digest_env.py [--obs state|pixels] [--steps 400]
    # at another commit, e.g.: PYTHONPATH=<git archive of REV>/src python benchmarks/digest_env.py
"""

from __future__ import annotations

import argparse
import hashlib

import gymnasium as gym
import numpy as np

from bocurriculum import numerics

numerics.apply()  # the pins before the env's Numba kernels load
from bocurriculum.envs import ENV_ID  # registers the env
from bocurriculum.envs.scripted import TrackFollower

SETTINGS = (  # (turn rate, obstacle probability, solid obstacles, frame skip)
    (0.3, 0.0, False, 4),
    (0.5, 0.1, False, 1),
    (0.7, 0.2, True, 4),
    (0.4, 0.15, False, 2),
    (0.3, 0.3, True, 1),
)


def digest(obs_type: str, kappa: float, p: float, solid: bool, frame_skip: int,
           steps: int) -> tuple[int, str]:
    env = gym.make(ENV_ID, obs_type=obs_type, turn_rate=kappa, obstacle_prob=p,
                   solid_obstacles=solid, frame_skip=frame_skip)
    rng = np.random.default_rng(1)
    h = hashlib.sha256()
    n = 0
    for episode in range(3):
        obs, _ = env.reset(seed=episode)
        driver = TrackFollower(env.unwrapped) if episode != 1 else None
        for t in range(steps):
            if driver is not None and t % 7:
                action = driver(obs)
            else:
                action = rng.uniform([-1, 0, 0], [1, 1, 1]).astype(np.float32)
            obs, reward, terminated, truncated, _ = env.step(action)
            h.update(np.ascontiguousarray(obs).tobytes())
            h.update(np.float64(reward).tobytes())
            n += 1
            if terminated or truncated:
                break
    env.close()
    return n, h.hexdigest()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--obs", choices=("state", "pixels"), default="state")
    parser.add_argument("--steps", type=int, default=400)
    args = parser.parse_args()
    total = hashlib.sha256()
    count = 0
    for setting in SETTINGS:
        n, d = digest(args.obs, *setting, steps=args.steps)
        kappa, p, solid, fs = setting
        print(f"{args.obs} kappa={kappa} p={p} solid={solid} frame_skip={fs}: {n} steps {d[:16]}")
        total.update(d.encode())
        count += n
    print(f"all: {count} steps {total.hexdigest()}")


if __name__ == "__main__":
    main()
