"""Module-level functions that executor tests run in worker processes (spawn needs imports)."""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path


def square(x: int) -> int:
    return x * x


def fail(message: str) -> None:
    raise RuntimeError(message)


def exit_hard(code: int) -> None:
    os._exit(code)


def kill_self_once(marker: str, value: int) -> int:
    """SIGKILLs its own process on the first call (no marker yet), returns ``value`` after."""
    path = Path(marker)
    if not path.exists():
        path.write_text(str(os.getpid()))
        os.kill(os.getpid(), signal.SIGKILL)
    return value


def interval(seconds: float) -> tuple[float, float, int]:
    """Sleeps; returns (start, end, pid) so tests can check calls overlapped."""
    start = time.time()
    time.sleep(seconds)
    return start, time.time(), os.getpid()


def unpicklable_result() -> object:
    return threading.Lock()


def parent_pid() -> int:
    return os.getppid()


def preloaded(modules: list[str]) -> dict[str, bool]:
    """Which of ``modules`` this worker had imported before the call began."""
    import sys

    return {name: name in sys.modules for name in modules}


class KillFirstAttempt:
    """A search objective whose worker SIGKILLs itself the first time it meets ``trial``.

    A marker file in ``root`` remembers the first attempt across processes.
    """

    def __init__(self, root: str, trial: int) -> None:
        self.root, self.trial = root, trial

    def __call__(self, point: list[int], trial_id: int, seed: int, attempt: int) -> dict:
        if trial_id == self.trial:
            kill_self_once(str(Path(self.root) / f"killed-{trial_id}"), 0)
        return {"objective": -float(sum((p - 200) ** 2 for p in point)), "pid": os.getpid()}


def noisy_value(point: list[int], trial_id: int, seed: int, attempt: int) -> dict:
    """A noisy quadratic whose value is fixed by (point, seed); early runs sleep a little
    so that finish orders differ between executors."""
    import numpy as np

    rng = np.random.default_rng([seed, *point])
    if trial_id <= 2 and seed == 0:
        time.sleep(0.5)
    return {"objective": -float(sum((p - 200) ** 2 for p in point)) / 10.0
            + float(rng.normal(0.0, 20.0))}


def write_pid_and_sleep(path: str, seconds: float) -> None:
    Path(path).write_text(str(os.getpid()))
    time.sleep(seconds)


def orphan_driver(pid_file: str) -> None:
    """Driver for the orphan test: starts a long call, then waits to be killed."""
    from bocurriculum.executors import LocalExecutor

    executor = LocalExecutor(1)
    executor.submit("long", write_pid_and_sleep, pid_file, 60.0)
    executor.wait(120)


if __name__ == "__main__":
    import sys

    orphan_driver(sys.argv[1])


def env_value(name):
    """The worker's value of one environment variable."""
    import os

    return os.environ.get(name)
