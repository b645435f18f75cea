"""Objectives, an in-process executor and a driver script for the search tests.

Kept free of heavy imports: the local executor's spawned workers import this module.
"""

from __future__ import annotations

import os
import signal
import sys
import time
from collections.abc import Callable, Hashable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

BOTH_BOUNDS = [[150, 250], [330, 450], [730, 830]]
BOTH_LENGTH_SCALES = [19.9, 26.5, 21.15]


def bump(point: Any, centre: Any = (201, 428, 755), width: Any = (30, 36, 30),
         top: float = 100.0) -> float:
    """A Gaussian bump: maximum ``top`` at ``centre``, about 0 far from it."""
    z = (np.asarray(point, dtype=float) - np.asarray(centre)) / np.asarray(width)
    return float(top * np.exp(-0.5 * np.sum(z**2)))


def bump_objective(point: list[int], trial_id: int, attempt: int) -> dict[str, Any]:
    return {"objective": bump(point), "curve": [1.0, 2.0], "trial": trial_id}


@dataclass(frozen=True)
class CountingObjective:
    """The bump, recording each execution as files in ``root``.

    ``start-<trial>-<attempt>-<pid>`` when it starts, ``finish-<trial>-<attempt>`` when it
    ends, so a test can count how often each trial ran.
    """

    root: str
    sleep_s: float = 0.0

    def __call__(self, point: list[int], trial_id: int, attempt: int) -> dict[str, Any]:
        root = Path(self.root)
        (root / f"start-{trial_id}-{attempt}-{os.getpid()}").touch()
        time.sleep(self.sleep_s)
        (root / f"finish-{trial_id}-{attempt}").touch()
        return {"objective": bump(point), "artefacts": {"dir": str(root)}}


@dataclass(frozen=True)
class FlakyObjective:
    """Raises on the first ``n_fail`` attempts of the trials in ``fail_trials``."""

    fail_trials: tuple[int, ...]
    n_fail: int

    def __call__(self, point: list[int], trial_id: int, attempt: int) -> dict[str, Any]:
        if trial_id in self.fail_trials and attempt <= self.n_fail:
            raise RuntimeError(f"flaky failure of trial {trial_id} attempt {attempt}")
        return {"objective": bump(point)}


@dataclass(frozen=True)
class KillOnceObjective:
    """SIGKILLs its own worker on the first attempt of ``trial``; the bump otherwise."""

    trial: int

    def __call__(self, point: list[int], trial_id: int, attempt: int) -> dict[str, Any]:
        if trial_id == self.trial and attempt == 1:
            os.kill(os.getpid(), signal.SIGKILL)
        return {"objective": bump(point), "pid": os.getpid()}


@dataclass(frozen=True)
class InterruptAt:
    """Raises KeyboardInterrupt in the driver (inline executor) when ``trial`` starts."""

    trial: int
    inner: Any

    def __call__(self, point: list[int], trial_id: int, attempt: int) -> dict[str, Any]:
        if trial_id == self.trial:
            raise KeyboardInterrupt
        return self.inner(point, trial_id, attempt)


class InlineExecutor:
    """Runs calls in this process, one per ``wait``, oldest first: fast loop-logic tests."""

    def __init__(self, parallel: int) -> None:
        self.parallel = parallel
        self.calls: list[tuple[Hashable, Callable[..., Any], tuple]] = []
        self.max_in_flight = 0

    @property
    def pending(self) -> int:
        return len(self.calls)

    def submit(self, key: Hashable, fn: Callable[..., Any], *args: Any) -> None:
        self.calls.append((key, fn, args))
        self.max_in_flight = max(self.max_in_flight, len(self.calls))

    def wait(self, timeout: float | None = None) -> list[Any]:
        from bocurriculum.executors.base import Outcome

        if not self.calls:
            return []
        key, fn, args = self.calls.pop(0)
        try:
            return [Outcome(key, True, fn(*args))]
        except Exception as exc:  # noqa: BLE001 - reported like a worker's error
            return [Outcome(key, False, f"{type(exc).__name__}: {exc}")]

    def shutdown(self) -> None:
        self.calls.clear()


def main(argv: list[str]) -> None:
    """Driver for the crash test: ``python search_tasks.py RUN_DIR N_WARMUP N_TRIALS SLEEP``."""
    # Imported here, not at the top: spawned workers re-import this file as __mp_main__.
    from bocurriculum.executors import make_executor
    from bocurriculum.search import CurriculumBO, Journal, run_search, warmup_points

    run_dir, n_warmup, n_trials, sleep_s = argv[0], int(argv[1]), int(argv[2]), float(argv[3])
    optimizer = CurriculumBO(BOTH_BOUNDS, BOTH_LENGTH_SCALES, seed=0, n_restarts=5,
                             n_candidates=500)
    with Journal(Path(run_dir) / "journal.sqlite") as journal, \
            make_executor("local", 1) as executor:
        result = run_search(CountingObjective(run_dir, sleep_s), optimizer, journal, executor,
                            warmup_points(BOTH_BOUNDS, n_warmup), n_trials, progress=False,
                            poll_s=0.2)
    print("best", result.best.id if result.best else None, flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
