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
