"""Search overhead and parallel speed-up.

1. Time of ``tell`` (one GP fit) and ``ask`` (UCB maximisation) of the optimiser with the
   paper's settings after 5, 10 and 19 observations, and of a batch ``ask(2)`` with one
   pending point.
2. Wall time of a search of ``--trials`` trials of 2 seeds each, every seed a CPU-bound run (a
   fixed pure-Python loop, about ``--work-s`` seconds on one idle core; not a sleep), with
   K = 1 and K = 2 runs in flight, on the local executor and, if installed, on Ray; the
   speed-up is ``T(K=1) / T(K=2)``.

Run: ``python benchmarks/bench_search.py [--work-s 5] [--trials 4] [--executors local,ray]``.
Heavy imports live inside functions: the local executor's spawned workers re-import this
file, and they only need ``cpu_objective``.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

BOUNDS = [[150, 250], [330, 450], [730, 830]]
LENGTH_SCALES = [19.9, 26.5, 21.15]


def spin(n: int) -> int:
    """A fixed amount of single-threaded CPU work: ``n`` iterations of integer arithmetic."""
    acc = 0
    for i in range(n):
        acc = (acc + i * i) % 1_000_003
    return acc


class CpuObjective:
    """A trial that does ``iterations`` of :func:`spin` and scores the point."""

    def __init__(self, iterations: int) -> None:
        self.iterations = iterations

    def __call__(self, point: list[int], trial_id: int, seed: int, attempt: int) -> dict:
        start = time.time()
        spin(self.iterations)
        score = -sum((p - c) ** 2 for p, c in zip(point, (200, 390, 780), strict=True))
        return {"objective": float(score), "work_s": time.time() - start}


def calibrate(seconds: float) -> int:
    """Iterations of :func:`spin` that take about ``seconds`` on one core now."""
    n = 200_000
    while True:
        start = time.perf_counter()
        spin(n)
        took = time.perf_counter() - start
        if took > 0.3:
            return int(n * seconds / took)
        n *= 2


def bench_ask_tell(repeats: int) -> list[tuple[int, float, float, float]]:
    import numpy as np

    from bocurriculum.search import CurriculumBO, warmup_points

    def f(x: list[int]) -> float:
        z = (np.asarray(x, float) - [201, 428, 755]) / [30, 36, 30]
        return float(100 * np.exp(-0.5 * np.sum(z**2)))

    # One sequence of 19 points: the warm-up, then the optimiser's own choices.
    bo = CurriculumBO(BOUNDS, LENGTH_SCALES)
    points = warmup_points(BOUNDS, 5)
    bo.tell(points, [f(p) for p in points])
    while len(points) < 19:
        (p,) = bo.ask()
        bo.tell(p, f(p))
        points.append(p)

    rows = []
    for n in (5, 10, 19):
        tells, asks, batches = [], [], []
        for _ in range(repeats):
            opt = CurriculumBO(BOUNDS, LENGTH_SCALES)
            opt.tell(points[: n - 1], [f(p) for p in points[: n - 1]])
            t = time.perf_counter()
            opt.tell(points[n - 1], f(points[n - 1]))
            tells.append(time.perf_counter() - t)
            t = time.perf_counter()
            opt.ask()
            asks.append(time.perf_counter() - t)
            t = time.perf_counter()
            opt.ask(2, pending=[[200, 390, 780]])
            batches.append(time.perf_counter() - t)
        rows.append((n, statistics.median(tells), statistics.median(asks),
                     statistics.median(batches)))
    return rows


def bench_parallel(executor_name: str, parallel: int, iterations: int, trials: int
                   ) -> tuple[float, float]:
    """Wall time of the search and mean time of one trial's work, as measured in the trial."""
    from bocurriculum.executors import make_executor
    from bocurriculum.search import CurriculumBO, Journal, run_search, warmup_points

    n_warmup = min(trials, 2)
    with tempfile.TemporaryDirectory() as tmp, \
            Journal(Path(tmp) / "journal.sqlite") as journal, \
            make_executor(executor_name, parallel) as executor:
        start = time.perf_counter()
        result = run_search(CpuObjective(iterations), CurriculumBO(BOUNDS, LENGTH_SCALES),
                            journal, executor, warmup_points(BOUNDS, n_warmup),
                            trials - n_warmup, seeds=(0, 1), parallel=parallel,
                            progress=False, poll_s=0.2)
        elapsed = time.perf_counter() - start
    if result.n_done != trials:
        raise RuntimeError(f"{executor_name} K={parallel}: {result.n_done}/{trials} trials done")
    return elapsed, statistics.mean(r.metrics["work_s"] for t in result.trials for r in t.runs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work-s", type=float, default=5.0, help="CPU seconds per trial")
    parser.add_argument("--trials", type=int, default=4, help="trials per search (even)")
    parser.add_argument("--repeats", type=int, default=5, help="repeats of ask/tell timings")
    parser.add_argument("--executors", default="local,ray", help="comma-separated")
    args = parser.parse_args()
    from bocurriculum import numerics

    numerics.apply()  # before NumPy loads; the workers inherit the pins (docs/numerics.md)
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load average {os.getloadavg()[0]:.2f} at start")
    print(f"\n## Optimiser overhead (median of {args.repeats}, seconds)\n")
    print("| observations | tell (GP fit) | ask(1) | ask(2, 1 pending) |")
    print("|---:|---:|---:|---:|")
    for n, tell, ask, batch in bench_ask_tell(args.repeats):
        print(f"| {n} | {tell:.3f} | {ask:.3f} | {batch:.3f} |")

    iterations = calibrate(args.work_s)
    names = [n for n in args.executors.split(",") if n]
    if "ray" in names:
        try:
            import ray  # noqa: F401
        except ImportError:
            print("\n(ray not installed: skipped)")
            names.remove("ray")
    print(f"\n## Parallel runs: {args.trials} trials x 2 seeds, each run {iterations:,} loop "
          f"iterations (~{args.work_s:g} s of one core)\n")
    print("Run time: one run's work as timed inside it (longer than ~work-s when other")
    print("processes compete for the cores). Overhead: wall - 2 * trials * run time / K.\n")
    print("| executor | K | wall (s) | run time (s) | overhead (s) | speed-up vs K=1 |")
    print("|---|---:|---:|---:|---:|---:|")
    for name in names:
        base = None
        for k in (1, 2):
            wall, work = bench_parallel(name, k, iterations, args.trials)
            base = base or wall
            print(f"| {name} | {k} | {wall:.1f} | {work:.1f} | "
                  f"{wall - 2 * args.trials * work / k:.1f} | {base / wall:.2f}x |", flush=True)
    print(f"\nload average {os.getloadavg()[0]:.2f} at the end (other processes share the cores)")


if __name__ == "__main__":
    main()
