"""Objectives, in-process executors and a driver script for the search tests.

Every objective has the search's signature ``objective(point, trial_id, seed, attempt)``.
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


def noisy_bump(point: Any, seed: int, sd: float) -> float:
    """The bump plus Gaussian noise of standard deviation ``sd`` that is a fixed function of
    ``(point, seed)``: the same run always scores the same."""
    if sd == 0:
        return bump(point)
    noise = np.random.default_rng([int(seed), *(int(v) for v in point)]).standard_normal()
    return bump(point) + sd * float(noise)


def bump_objective(point: list[int], trial_id: int, seed: int, attempt: int) -> dict[str, Any]:
    return {"objective": bump(point), "curve": [1.0, 2.0], "trial": trial_id, "seed": seed}


@dataclass(frozen=True)
class NoisyObjective:
    """:func:`noisy_bump`; the runs ``(trial, seed)`` in ``slow`` first sleep ``delay_s``.

    The value does not depend on ``slow``; the finish order of concurrent runs does: e.g.
    with two workers and two seeds per trial, ``slow=((1, 0),)`` lets trial 2 finish before
    trial 1.
    """

    sd: float = 20.0
    slow: tuple[tuple[int, int], ...] = ()
    delay_s: float = 0.0

    def __call__(self, point: list[int], trial_id: int, seed: int, attempt: int
                 ) -> dict[str, Any]:
        if (trial_id, seed) in self.slow:
            time.sleep(self.delay_s)
        return {"objective": noisy_bump(point, seed, self.sd)}


@dataclass(frozen=True)
class CountingObjective:
    """:func:`noisy_bump` (``sd`` 0: the bump), recording each execution as files in ``root``.

    ``start-<trial>-<seed>-<attempt>-<pid>`` when it starts, ``finish-<trial>-<seed>-<attempt>``
    when it ends, so a test can count how often each run ran.
    """

    root: str
    sleep_s: float = 0.0
    sd: float = 0.0

    def __call__(self, point: list[int], trial_id: int, seed: int, attempt: int
                 ) -> dict[str, Any]:
        root = Path(self.root)
        (root / f"start-{trial_id}-{seed}-{attempt}-{os.getpid()}").touch()
        time.sleep(self.sleep_s)
        (root / f"finish-{trial_id}-{seed}-{attempt}").touch()
        return {"objective": noisy_bump(point, seed, self.sd), "artefacts": {"dir": str(root)}}


@dataclass(frozen=True)
class FlakyObjective:
    """Raises on the first ``n_fail`` attempts of the runs of ``fail_trials`` (only those of
    ``fail_seeds`` when given); :func:`noisy_bump` otherwise."""

    fail_trials: tuple[int, ...]
    n_fail: int
    fail_seeds: tuple[int, ...] | None = None
    sd: float = 0.0

    def __call__(self, point: list[int], trial_id: int, seed: int, attempt: int
                 ) -> dict[str, Any]:
        if (trial_id in self.fail_trials and attempt <= self.n_fail
                and (self.fail_seeds is None or seed in self.fail_seeds)):
            raise RuntimeError(f"flaky failure of trial {trial_id} seed {seed} attempt {attempt}")
        return {"objective": noisy_bump(point, seed, self.sd)}


@dataclass(frozen=True)
class KillOnceObjective:
    """SIGKILLs its own worker on the first attempt of run ``(trial, seed)``; the bump
    otherwise."""

    trial: int
    seed: int = 0

    def __call__(self, point: list[int], trial_id: int, seed: int, attempt: int
                 ) -> dict[str, Any]:
        if (trial_id, seed) == (self.trial, self.seed) and attempt == 1:
            os.kill(os.getpid(), signal.SIGKILL)
        return {"objective": bump(point), "pid": os.getpid()}


@dataclass(frozen=True)
class InterruptAt:
    """Raises KeyboardInterrupt in the driver (inline executor) when run ``(trial, seed)``
    starts."""

    trial: int
    seed: int
    inner: Any

    def __call__(self, point: list[int], trial_id: int, seed: int, attempt: int
                 ) -> dict[str, Any]:
        if (trial_id, seed) == (self.trial, self.seed):
            raise KeyboardInterrupt
        return self.inner(point, trial_id, seed, attempt)


class InlineExecutor:
    """Runs calls in this process, one per ``wait``, oldest first: fast loop-logic tests.

    With ``salt`` set, each ``wait`` runs a pseudo-random one of the calls in flight instead
    (a different finish order per salt, reproducible).
    """

    def __init__(self, parallel: int, salt: int | None = None) -> None:
        self.parallel = parallel
        self.calls: list[tuple[Hashable, Callable[..., Any], tuple]] = []
        self.max_in_flight = 0
        self.finished: list[Hashable] = []
        self._rng = None if salt is None else np.random.default_rng(salt)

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
        i = 0 if self._rng is None else int(self._rng.integers(len(self.calls)))
        key, fn, args = self.calls.pop(i)
        self.finished.append(key)
        try:
            return [Outcome(key, True, fn(*args))]
        except Exception as exc:  # noqa: BLE001 - reported like a worker's error
            return [Outcome(key, False, f"{type(exc).__name__}: {exc}")]

    def shutdown(self) -> None:
        self.calls.clear()


def driver_optimizer() -> Any:
    from bocurriculum.search import CurriculumBO

    return CurriculumBO(BOTH_BOUNDS, BOTH_LENGTH_SCALES, seed=0, n_restarts=5, n_candidates=500)


DRIVER_SEEDS = {"seeds": (0,), "first_seeds": (0, 1)}


def main(argv: list[str]) -> None:
    """Driver for the crash test:
    ``python search_tasks.py RUN_DIR N_WARMUP N_TRIALS SLEEP SD PARALLEL``."""
    # Imported here, not at the top: spawned workers re-import this file as __mp_main__.
    from bocurriculum.executors import make_executor
    from bocurriculum.search import Journal, run_search, warmup_points

    run_dir, n_warmup, n_trials = argv[0], int(argv[1]), int(argv[2])
    sleep_s, sd, parallel = float(argv[3]), float(argv[4]), int(argv[5])
    with Journal(Path(run_dir) / "journal.sqlite") as journal, \
            make_executor("local", parallel) as executor:
        result = run_search(CountingObjective(run_dir, sleep_s, sd), driver_optimizer(), journal,
                            executor, warmup_points(BOTH_BOUNDS, n_warmup), n_trials,
                            progress=False, poll_s=0.2, **DRIVER_SEEDS)
    print("best", result.best.id if result.best else None, flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
