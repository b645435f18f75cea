"""Training and evaluation throughput for different process layouts, on this machine.

Measures agent timesteps per second of PPO training (rollouts + updates) with the ``quick``
preset's hyperparameters for:

* one process, one env (``DummyVecEnv``, n_envs=1)
* one process, four envs in lockstep (``DummyVecEnv``, n_envs=4: the preset's layout)
* one run on a ``SubprocVecEnv`` with one env process per core
* two independent runs at once, one process each (how the study uses two cores)

and the time to evaluate a trained-size policy on N hard-set episodes with 1 and 2 workers.

    python benchmarks/bench_training.py [--timesteps 8192] [--episodes 100]
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import tempfile
import time


def _train_rate(n_envs: int, timesteps: int, subproc: bool = False) -> float:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor

    from bocurriculum.config import load_config
    from bocurriculum.curriculum import CurriculumSchedule
    from bocurriculum.study.pipeline import default_curriculum
    from bocurriculum.training.run import make_env

    torch.set_num_threads(1)
    cfg = load_config("quick")
    schedule = CurriculumSchedule(default_curriculum(cfg))
    fns = [lambda: make_env(cfg, schedule)] * n_envs
    venv = VecMonitor(SubprocVecEnv(fns, start_method="fork") if subproc else DummyVecEnv(fns))
    p = cfg.ppo
    model = PPO("MlpPolicy", venv, n_steps=p.n_steps, batch_size=p.batch_size,
                n_epochs=p.n_epochs, policy_kwargs={"net_arch": list(p.net_arch)}, seed=0,
                device="cpu", verbose=0)
    model.learn(p.n_steps * n_envs)  # warm-up (imports, first allocations)
    t0 = time.perf_counter()
    model.learn(timesteps, reset_num_timesteps=False)
    rate = timesteps / (time.perf_counter() - t0)
    venv.close()
    return rate


def _worker(args):
    return _train_rate(*args)


def eval_seconds(episodes: int, workers: int, model_path: str) -> float:
    from bocurriculum.config import load_config
    from bocurriculum.evaluation import episode_specs, evaluate
    from bocurriculum.training import ModelPolicy

    cfg = load_config("quick")
    specs = episode_specs("hard", episodes, "test")
    t0 = time.perf_counter()
    evaluate(specs, ModelPolicy(path=model_path), cfg.env.kwargs(), workers=workers)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--timesteps", type=int, default=8192)
    ap.add_argument("--episodes", type=int, default=100)
    args = ap.parse_args()
    cores = os.cpu_count() or 1
    ts = args.timesteps
    print(f"{cores} cores; quick preset PPO; {ts} timesteps per measurement")
    rows = [
        ("1 process, DummyVecEnv n_envs=1", _train_rate(1, ts)),
        ("1 process, DummyVecEnv n_envs=4", _train_rate(4, ts)),
        (f"1 run, SubprocVecEnv n_envs={cores}", _train_rate(cores, ts, subproc=True)),
    ]
    ctx = mp.get_context("spawn")
    with ctx.Pool(2) as pool:  # each worker times its own run after its warm-up
        rates = pool.map(_worker, [(4, ts)] * 2)
    rows.append(("2 runs at once, DummyVecEnv n_envs=4 each (total)", sum(rates)))
    base = rows[0][1]
    print(f"{'layout':55s} {'timesteps/s':>12s} {'x first':>8s}")
    for name, rate in rows:
        print(f"{name:55s} {rate:12,.0f} {rate / base:8.2f}")

    import gymnasium as gym
    from stable_baselines3 import PPO

    from bocurriculum.envs import ENV_ID
    from bocurriculum.training.run import make_env  # noqa: F401  (env registration)

    with tempfile.TemporaryDirectory() as tmp:
        env = gym.make(ENV_ID, obs_type="state", frame_skip=4)
        model = PPO("MlpPolicy", env, policy_kwargs={"net_arch": [64, 64]}, device="cpu")
        path = os.path.join(tmp, "m.zip")
        model.save(path)
        for w in (1, 2):
            s = eval_seconds(args.episodes, w, path)
            print(f"evaluation, {args.episodes} hard episodes, {w} worker(s): {s:.1f} s "
                  f"({args.episodes / s:.1f} episodes/s; 500 episodes: ~{500 / args.episodes * s:.0f} s)")


if __name__ == "__main__":
    main()
