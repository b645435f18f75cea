"""Worker start-up of the local executor: the preloaded fork server against ``spawn``.

Every training run and every agent's test of a study is one call of
:class:`bocurriculum.executors.LocalExecutor`, in a fresh process. This measures, per call,
the wall time from ``submit`` to its result for a call that does what each run does before
it trains (import the training stack, build a quick-preset PPO model with its Adam
optimiser, run one update-free forward pass), in rounds that alternate the two start
methods:

* ``forkserver``: the executor as it is (workers forked from a server that imported
  the modules registered with ``executors.local.preload`` (the study's stack) once; its own start is paid by the first call of a process
  and reported apart);
* ``spawn``: the same executor with a ``spawn`` context (a fresh interpreter per call, as
  before).

    python benchmarks/bench_executor.py [--calls 6]
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import platform
import statistics
import time

from bocurriculum import numerics

numerics.apply()  # the pins before NumPy and torch load
import bocurriculum.study.pipeline  # noqa: F401  (the study's modules, as its driver has them)
from bocurriculum.executors import LocalExecutor


def build_model() -> float:
    """What a training run does before its first rollout; returns its own seconds."""
    t0 = time.perf_counter()
    import torch
    from stable_baselines3 import PPO

    from bocurriculum.config import load_config
    from bocurriculum.envs.car_racing import CarRacingObstacles
    from bocurriculum.study.pipeline import default_curriculum

    cfg = load_config("quick")
    default_curriculum(cfg)
    torch.set_num_threads(1)

    env = CarRacingObstacles(**cfg.env.kwargs())
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=64, device="cpu")
    obs, _ = env.reset(seed=0)
    model.predict(obs, deterministic=True)
    env.close()
    return time.perf_counter() - t0


def one_call(ex: LocalExecutor, key: int) -> tuple[float, float]:
    t0 = time.perf_counter()
    ex.submit(key, build_model)
    while True:
        out = ex.wait(60)
        if out:
            assert out[0].ok, out[0].value
            return time.perf_counter() - t0, float(out[0].value)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--calls", type=int, default=6, help="calls per start method")
    args = ap.parse_args()
    print(f"machine: {platform.processor() or platform.machine()}, {mp.cpu_count()} cores, "
          f"Python {platform.python_version()}")
    fork, spawn = LocalExecutor(1), LocalExecutor(1)
    spawn._ctx = mp.get_context("spawn")
    first, _ = one_call(fork, -1)  # starts the fork server (imports PRELOAD once)
    times: dict[str, list[tuple[float, float]]] = {"forkserver": [], "spawn": []}
    for i in range(args.calls):
        times["forkserver"].append(one_call(fork, i))
        times["spawn"].append(one_call(spawn, i))
    fork.shutdown()
    spawn.shutdown()
    print(f"fork server start + first call: {first:.2f} s (once per driver process)")
    print(f"{'start method':14s} {'submit to result':>18s} {'inside the call':>16s}")
    med = {}
    for name, rows in times.items():
        med[name] = statistics.median(r[0] for r in rows)
        inner = statistics.median(r[1] for r in rows)
        print(f"{name:14s} {med[name]:16.2f} s {inner:14.2f} s")
    print(f"spawn / forkserver: {med['spawn'] / med['forkserver']:.1f}x per call "
          f"({med['spawn'] - med['forkserver']:.2f} s saved per training run or test)")


if __name__ == "__main__":
    main()
