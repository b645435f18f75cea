"""Training throughput: this code against a reference commit, the env's share of a training
run, the CNN options for the paper's pixel setting, and the process layouts.

Sections (each measured on one core unless it says otherwise, torch with one thread):

1. **quick preset, this code vs ``--reference``** (default ``cda9798``, the code before
   issue 10's speed-ups), agent timesteps per CPU second and the share of the time spent
   inside the envs: (a) a whole training run as ``bocurriculum train --preset quick`` runs it
   (``train()``: rollouts, updates, episode logs, validation every 40 episodes, checkpoints;
   ``--run-episodes`` long, 200 by default), (b) PPO's ``learn`` loop alone (state
   observations, 4 envs in one process, MLP 64x64). The reference is checked out with
   ``git archive`` and run as a subprocess with its own ``src`` on ``PYTHONPATH``; rounds
   alternate between the two, and the ratio is the median of the per-round ratios (machine
   noise hits both alike).
2. **CNN options** (pixels): SB3's NatureCNN on our 96x96x3 frames (the paper's observation),
   rl-zoo's CarRacing recipe (64x64 grayscale, frame stack 2, frame skip 2), each with torch
   threads 1 and 2 and in channels-last memory format; then the ``pixels`` preset's own
   training and evaluation rates (what ``bocurriculum run --preset pixels --dry-run``
   measures).
3. ``--layouts``: process layouts for state training (one env, four envs, SubprocVecEnv, two
   runs at once) and evaluation with 1 and 2 workers.

    python benchmarks/bench_training.py [--timesteps 8192] [--rounds 3] [--reference REV]
                                        [--run-episodes 200] [--cnn-timesteps 2048]
                                        [--skip-quick] [--skip-cnn] [--layouts]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

# Run in a subprocess against the code on its PYTHONPATH (this or the reference commit), the way
# its train() builds a run (its vector env class); only APIs that both have: load_config,
# CurriculumSchedule(curriculum), make_env(cfg, schedule), study.pipeline.default_curriculum.
_QUICK_RATE = r"""
import json, os, sys, time
os.sched_setaffinity(0, {int(sys.argv[2])})
import torch
torch.set_num_threads(1)
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor
try:  # the vector env train() uses (LockstepVecEnv since issue 10)
    from bocurriculum.training.vec_env import LockstepVecEnv as DummyVecEnv
except ImportError:
    pass
try:  # train() runs PPO without torch.distributions' argument checks (since issue 10)
    from bocurriculum.training.policy import unchecked_distributions
except ImportError:
    from contextlib import nullcontext as unchecked_distributions
from bocurriculum.config import load_config
from bocurriculum.curriculum import CurriculumSchedule
from bocurriculum.study.pipeline import default_curriculum
from bocurriculum.training.run import make_env

cfg = load_config("quick")
schedule = CurriculumSchedule(default_curriculum(cfg))
dummy = DummyVecEnv([lambda: make_env(cfg, schedule)] * cfg.train.n_envs)
env_time = [0.0]
inner = dummy.step_wait
def timed():
    t = time.perf_counter()
    out = inner()
    env_time[0] += time.perf_counter() - t
    return out
dummy.step_wait = timed
venv = VecMonitor(dummy)
venv.seed(0)
p = cfg.ppo
model = PPO("MlpPolicy", venv, n_steps=p.n_steps, batch_size=p.batch_size, n_epochs=p.n_epochs,
            learning_rate=p.learning_rate, policy_kwargs={"net_arch": list(p.net_arch)}, seed=0,
            device="cpu", verbose=0)
model.learn(p.n_steps * cfg.train.n_envs)  # warm-up: imports, first allocations
n = int(sys.argv[1])
env_time[0] = 0.0
t0 = time.process_time(), time.perf_counter()
with unchecked_distributions():
    model.learn(n, reset_num_timesteps=False)
cpu, wall = time.process_time() - t0[0], time.perf_counter() - t0[1]
print(json.dumps({"rate": n / cpu, "wall_rate": n / wall, "env_share": env_time[0] / wall}))
"""


# A whole quick-preset training run, as `bocurriculum train --preset quick` runs it (train():
# rollouts and updates, episode logs, validation every 40 episodes, checkpoints), shortened to
# argv[1] episodes; the env's share is the time inside the env's step and reset (validation
# episodes included). Imports come before the clock.
_FULL_RUN = r"""
import json, os, sys, tempfile, time
os.sched_setaffinity(0, {int(sys.argv[2])})
import torch, torch._dynamo, stable_baselines3  # noqa: F401  (imports before the clock)
from bocurriculum.config import load_config
from bocurriculum.envs.car_racing import CarRacingObstacles
from bocurriculum.study.pipeline import default_curriculum
from bocurriculum.training.run import train

env_time = [0.0]
def timed(inner):
    def method(self, *args, **kwargs):
        t = time.perf_counter()
        out = inner(self, *args, **kwargs)
        env_time[0] += time.perf_counter() - t
        return out
    return method
CarRacingObstacles.step = timed(CarRacingObstacles.step)
CarRacingObstacles.reset = timed(CarRacingObstacles.reset)
cfg = load_config("quick", overrides={"train": {"episodes": int(sys.argv[1])}})
with tempfile.TemporaryDirectory() as run_dir:
    t0 = time.process_time(), time.perf_counter()
    train(cfg, default_curriculum(cfg), run_dir, scheme="default", progress=False)
    cpu, wall = time.process_time() - t0[0], time.perf_counter() - t0[1]
n = cfg.total_timesteps
print(json.dumps({"rate": n / cpu, "wall_rate": n / wall, "env_share": env_time[0] / wall}))
"""


def _core() -> int:
    return min(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 0


def quick_rate(src: Path, timesteps: int, script: str = _QUICK_RATE) -> dict:
    """One measurement of the quick preset's training with the code in ``src``."""
    env = {**os.environ, "PYTHONPATH": str(src), "SDL_VIDEODRIVER": "dummy"}
    out = subprocess.run([sys.executable, "-c", script, str(timesteps), str(_core())],
                         env=env, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise RuntimeError(f"measurement with {src} failed:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def checkout(rev: str, into: Path) -> Path:
    """``src`` of commit ``rev`` (via ``git archive``) under ``into``."""
    data = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "src"], capture_output=True,
                          check=True).stdout
    tar = into / "src.tar"
    tar.write_bytes(data)
    with tarfile.open(tar) as t:
        t.extractall(into, filter="data")
    return into / "src"


def _report(title: str, rows: dict[str, list[dict]], goal: float = 1.6) -> None:
    (ours, base) = rows.values()
    ratio = float(np.median([a["rate"] / b["rate"] for a, b in zip(ours, base, strict=True)]))
    print(title)
    print(f"{'code':34s} {'timesteps/s':>12s} {'env share':>10s}")
    for name, rs in rows.items():
        print(f"{name:34s} {np.median([r['rate'] for r in rs]):12,.0f} "
              f"{np.median([r['env_share'] for r in rs]):10.0%}")
    verdict = "PASS" if ratio >= goal else "FAIL"
    print(f"{verdict}: >= {goal}x the reference's timesteps/s (measured {ratio:.2f}x)")


def section_quick(args) -> None:
    names = ("this code", f"reference {args.reference}")
    loop: dict[str, list[dict]] = {n: [] for n in names}
    run: dict[str, list[dict]] = {n: [] for n in names}
    with tempfile.TemporaryDirectory() as tmp:
        ref = checkout(args.reference, Path(tmp))
        for _ in range(args.rounds):
            for name, src in zip(names, (ROOT / "src", ref), strict=True):
                loop[name].append(quick_rate(src, args.timesteps))
                if args.run_episodes:
                    run[name].append(quick_rate(src, args.run_episodes, _FULL_RUN))
    rounds = f"{args.rounds} alternating rounds (median; rate = timesteps per CPU second)"
    if args.run_episodes:
        _report(f"\n1a. a quick-preset training run (train(), {args.run_episodes} episodes: "
                f"rollouts, updates, validation, checkpoints), one core, {rounds}", run)
    _report(f"\n1b. PPO's learn loop alone, quick preset, one core, {args.timesteps} timesteps "
            f"after a warm-up rollout, {rounds}", loop)


# ------------------------------------------------------------------------------ CNN options
def _cnn_env(recipe: str):
    import gymnasium as gym

    from bocurriculum.envs import ENV_ID  # registers the env

    if recipe == "nature96":
        return gym.make(ENV_ID, obs_type="pixels", frame_skip=1)
    # rl-zoo's CarRacing recipe: frame skip 2, 64x64 grayscale, 2 frames stacked
    env = gym.make(ENV_ID, obs_type="pixels", frame_skip=2)
    env = gym.wrappers.GrayscaleObservation(env, keep_dim=False)
    env = gym.wrappers.ResizeObservation(env, (64, 64))
    return gym.wrappers.FrameStackObservation(env, 2)  # (2, 64, 64): channels first


def cnn_rate(recipe: str, threads: int, channels_last: bool, timesteps: int) -> float:
    """PPO (CnnPolicy, SB3's NatureCNN) agent timesteps per second of wall time."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

    torch.set_num_threads(threads)
    venv = VecMonitor(DummyVecEnv([lambda: _cnn_env(recipe)]))
    model = PPO("CnnPolicy", venv, n_steps=512, batch_size=128, n_epochs=4, seed=0,
                device="cpu", verbose=0)
    if channels_last:
        model.policy.to(memory_format=torch.channels_last)
    model.learn(512)  # warm-up
    t0 = time.perf_counter()
    model.learn(timesteps, reset_num_timesteps=False)
    rate = timesteps / (time.perf_counter() - t0)
    venv.close()
    return rate


def _cnn_worker(args) -> float:
    return cnn_rate(*args)


def section_cnn(args) -> None:
    print(f"\n2. CNN PPO on pixels (n_steps 512, batch 128, 4 epochs), {args.cnn_timesteps} "
          "timesteps after a warm-up, wall time")
    print(f"{'option':78s} {'timesteps/s':>12s} {'x first':>8s}")
    ctx = mp.get_context("spawn")
    rows = []
    for recipe, label in (("nature96", "NatureCNN, 96x96x3, frame skip 1"),
                          ("zoo64", "rl-zoo recipe: 64x64 gray, stack 2, frame skip 2")):
        for threads in (1, 2):
            for cl in (False, True):
                with ctx.Pool(1) as pool:  # a fresh process: no thread-pool state carried
                    rate = pool.apply(_cnn_worker, ((recipe, threads, cl, args.cnn_timesteps),))
                name = f"{label}, {threads} thread(s)" + (", channels-last" if cl else "")
                rows.append((name, rate))
    for name, rate in rows:
        print(f"{name:78s} {rate:12,.0f} {rate / rows[0][1]:8.2f}")
    with ctx.Pool(1) as pool:
        rates = pool.apply(_preset_rates, ("pixels",))
    print(f"the pixels preset's own training (96x96x3, action repeat 4, 4 envs, n_steps 256, "
          f"batch 256, 10 epochs, 1 thread): {1 / rates['train_s_per_step']:,.0f} timesteps/s; "
          f"its policy stepping the envs (validation, tests): "
          f"{1 / rates['env_s_per_step']:,.0f} timesteps/s")


def _preset_rates(preset: str) -> dict:
    """What `bocurriculum run --dry-run` measures for a preset: one PPO rollout and update,
    then the policy stepping the envs (bocurriculum.study.estimate)."""
    from bocurriculum.config import load_config
    from bocurriculum.study.estimate import measure_throughput

    return measure_throughput(load_config(preset))


# ---------------------------------------------------------------------------- layouts
def _train_rate(n_envs: int, timesteps: int, subproc: bool = False) -> float:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor

    from bocurriculum.config import load_config
    from bocurriculum.curriculum import CurriculumSchedule
    from bocurriculum.study.schemes import default_curriculum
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


def section_layouts(args) -> None:
    cores = os.cpu_count() or 1
    ts = args.timesteps
    print(f"\n3. layouts: {cores} cores; quick preset PPO; {ts} timesteps per measurement")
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

    from bocurriculum.envs import ENV_ID  # registers the env

    with tempfile.TemporaryDirectory() as tmp:
        env = gym.make(ENV_ID, obs_type="state", frame_skip=4)
        model = PPO("MlpPolicy", env, policy_kwargs={"net_arch": [64, 64]}, device="cpu")
        path = os.path.join(tmp, "m.zip")
        model.save(path)
        for w in (1, 2):
            s = eval_seconds(args.episodes, w, path)
            print(f"evaluation, {args.episodes} hard episodes, {w} worker(s): {s:.1f} s "
                  f"({args.episodes / s:.1f} episodes/s)")


def main() -> None:
    from bocurriculum import numerics

    numerics.apply()  # before torch loads; the runs' subprocesses inherit the pins
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--timesteps", type=int, default=8192)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--reference", default="cda9798",
                    help="commit to compare with (default: cda9798, before issue 10)")
    ap.add_argument("--run-episodes", type=int, default=200,
                    help="episodes of the whole training run of section 1a (0: skip it)")
    ap.add_argument("--cnn-timesteps", type=int, default=2048)
    ap.add_argument("--skip-cnn", action="store_true")
    ap.add_argument("--skip-quick", action="store_true", help="skip section 1")
    ap.add_argument("--layouts", action="store_true", help="also the process layouts")
    ap.add_argument("--episodes", type=int, default=100, help="evaluation episodes (layouts)")
    args = ap.parse_args()
    import platform

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}")
    if not args.skip_quick:
        section_quick(args)
    if not args.skip_cnn:
        if hasattr(os, "sched_setaffinity"):
            os.sched_setaffinity(0, set(os.sched_getaffinity(0)))  # threads 2 needs 2 cores
        section_cnn(args)
    if args.layouts:
        section_layouts(args)


if __name__ == "__main__":
    main()
