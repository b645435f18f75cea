"""The cost of a report's run-level statistics (bocurriculum.stats.runs).

Times, on synthetic data shaped like a study (``--schemes`` schemes x ``--seeds`` training
seeds x ``--episodes`` test episodes, and validation curves of ``--seeds`` seeds x
``--points`` points per scheme), what a report computes by bootstrap at ``--n-boot``
resamples: :func:`aggregate` of all schemes, :func:`probability_of_improvement` of the
reference against every other scheme, :func:`performance_profiles` and
:func:`sample_efficiency`. Prints the median over ``--rounds`` rounds (after one warm-up).

    python benchmarks/bench_report_stats.py [--schemes 5] [--seeds 10] [--episodes 100]
                                            [--points 20] [--n-boot 2000] [--rounds 5]

Measured once before and after rliable was dropped, on the development machine (2 shared
x86-64 cores, Python 3.11, NumPy 2.4.6, SciPy 1.17.1), with the defaults, median of 3 rounds,
both in one process (the old module imported from a copy; this file times only the current
code): the rliable-based implementation (rliable 1.2.0, arch 7.2.0) took 9.40 s, the NumPy
one 0.130 s, 72x less. About two thirds of the rest is ``sample_efficiency``'s trimmed means.
"""

from __future__ import annotations

import argparse
import statistics
import time
from types import ModuleType

import numpy as np

from bocurriculum.stats import runs


def study_like(n_schemes: int = 5, n_seeds: int = 10, n_episodes: int = 100,
               n_points: int = 20, seed: int = 0):
    """``(returns_by_scheme, curves)`` with a study's shapes: per scheme an
    ``(n_seeds, n_episodes)`` return matrix (an episode effect shared by all schemes, a seed
    effect, noise) and an ``(x, (n_seeds, n_points))`` validation curve."""
    rng = np.random.default_rng(seed)
    episode = rng.normal(0.0, 150.0, size=n_episodes)
    names = ["bo", "default", "manual", "random", "lp", "plr"][:n_schemes]
    returns, curves = {}, {}
    x = np.linspace(0.0, 2000.0, n_points)
    for k, name in enumerate(names):
        level = 300.0 + 40.0 * k
        returns[name] = (level + episode + rng.normal(0.0, 60.0, size=(n_seeds, 1))
                         + rng.normal(0.0, 80.0, size=(n_seeds, n_episodes)))
        growth = level * (1.0 - np.exp(-x / 600.0))
        curves[name] = (x, growth + rng.normal(0.0, 50.0, size=(n_seeds, n_points)))
    return returns, curves


def report_stats(rs: ModuleType, returns, curves, n_boot: int, seed: int = 0) -> None:
    """The bootstrapped run-level statistics of one report, computed by module ``rs`` (a
    module with :mod:`bocurriculum.stats.runs`'s functions)."""
    reference = next(iter(returns))
    rs.aggregate(returns, n_boot=n_boot, seed=seed)
    for scheme, r in returns.items():
        if scheme != reference:
            rs.probability_of_improvement(returns[reference], r, n_boot=n_boot, seed=seed)
    rs.performance_profiles(returns, n_boot=n_boot, seed=seed)
    rs.sample_efficiency(curves, n_boot=n_boot, seed=seed)


def time_stats(rs: ModuleType, returns, curves, n_boot: int, rounds: int) -> list[float]:
    """Seconds of :func:`report_stats` per round, after one untimed warm-up."""
    report_stats(rs, returns, curves, n_boot)
    times = []
    for _ in range(rounds):
        t = time.perf_counter()
        report_stats(rs, returns, curves, n_boot)
        times.append(time.perf_counter() - t)
    return times


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--schemes", type=int, default=5)
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--points", type=int, default=20)
    ap.add_argument("--n-boot", type=int, default=2000)
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    returns, curves = study_like(args.schemes, args.seeds, args.episodes, args.points)
    times = time_stats(runs, returns, curves, args.n_boot, args.rounds)
    print(f"run-level statistics: {args.schemes} schemes x {args.seeds} seeds x "
          f"{args.episodes} episodes, curves {args.seeds} x {args.points}, "
          f"n_boot={args.n_boot}: median {statistics.median(times):.4f} s over "
          f"{args.rounds} rounds (min {min(times):.4f} s)")


if __name__ == "__main__":
    main()
