"""Local executor: each call runs in its own fresh worker process on this machine.

One process per call rather than a process pool, so a worker that dies (``os._exit``,
SIGKILL, out of memory) fails only its own call: a pool would break and fail every call in
flight. Each call also starts from a clean process, which suits long training runs.

Workers are forked by a ``forkserver`` (not ``fork``: the driver may hold threads, torch
state and open files; the fork server is a fresh interpreter that has only imported modules,
run no torch operation and started no thread of ours) that has imported the training stack
once (torch, Stable-Baselines3, this package: what its users registered with ``preload``). A worker then starts in ~0.1 s
instead of the 2-3 s a ``spawn`` interpreter takes to import it all again, which counts for
every training run and test of a study. Where the fork server is not available the executor
falls back to ``spawn``. The fork server keeps the environment the driver had when it started
(at the first call): later changes to ``os.environ`` in the driver do not reach the workers.

Workers start with the numerics pinned (:mod:`bocurriculum.numerics`): before the fork server
or a spawned worker starts, the executor puts the pins of the driver's mode
(``BOCURRICULUM_NUMERICS``, default ``portable``) into the driver's environment, which they
inherit, so NumPy, torch and Numba load under them there; each worker then records its mode
(:func:`~bocurriculum.numerics.apply`) before it runs its call.

A worker watches its driver through its result pipe: if the driver dies (e.g. ``kill -9``)
the worker exits within a second instead of training on as an orphan next to the trial that
a resumed search redoes (the fork server exits once the driver and its workers are gone).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import re
import select
import signal
import sys
import threading
import traceback
from collections import deque
from collections.abc import Callable, Hashable
from dataclasses import dataclass
from multiprocessing.connection import Connection
from multiprocessing.connection import wait as wait_any
from pathlib import Path
from typing import Any

from bocurriculum import numerics
from bocurriculum.errors import ScriptGuardError
from bocurriculum.executors.base import Executor, Outcome, validate_parallel

_DRIVER_POLL_S = 0.5
_EXIT_GRACE_S = 2.0  # how long a worker may take to exit after sending its result / SIGTERM


#: Modules the fork server imports once: the package and what its users registered with
#: :func:`preload` (the study registers its training stack).
_PRELOAD: list[str] = ["bocurriculum"]


def preload(*modules: str) -> None:
    """Ask the fork server to import ``modules`` once, so that workers start with them loaded.
    The fork server starts once per process (:func:`start_server`, or the first call of any
    local executor) with the modules registered by then; later ones are imported by each
    worker as it needs them."""
    for name in modules:
        if name not in _PRELOAD:
            _PRELOAD.append(name)


def start_server() -> None:
    """Start the fork server now, in the background, with the modules registered so far: it
    imports them while the caller goes on (a study prints its plan and measures its
    throughput meanwhile), and the first worker forks as soon as they are loaded. A no-op
    once it runs, and where there is no fork server (``spawn``)."""
    ctx = _context()
    if ctx.get_start_method() == "forkserver":
        numerics.apply()  # the fork server starts with the pins in its environment
        from multiprocessing import forkserver

        forkserver.ensure_running()


def preloaded() -> tuple[str, ...]:
    """The modules registered for the fork server so far."""
    return tuple(_PRELOAD)


_GUARD = re.compile(r"""__name__\s*==\s*['"]__main__['"]|['"]__main__['"]\s*==\s*__name__""")


def check_main_guard() -> None:
    """Refuse, in one line naming the fix, to start workers from a script whose top level
    would start them again: multiprocessing's fork server and spawned workers run the script
    that ``python script.py`` started (as ``__mp_main__``), so an unguarded ``run_study(...)``
    at its top level runs in every worker too. A module run by ``python -m`` or by a console
    script, or an interactive session, is not run again and is not checked."""
    main = sys.modules.get("__main__")
    path = getattr(main, "__file__", None)
    if main is None or getattr(main, "__spec__", None) is not None or not path:
        return
    try:
        source = Path(path).read_text(errors="replace")
    except OSError:
        return
    if not _GUARD.search(source):
        raise ScriptGuardError(
            f"{path} starts bocurriculum's worker processes at its top level: put the call "
            "(run_study, ...) under `if __name__ == \"__main__\":`, since every worker "
            "process runs the script again (docs/api.md, 'A whole study')")


def _context():
    """The ``forkserver`` context, preloaded (see the module docstring), else ``spawn``."""
    try:
        ctx = mp.get_context("forkserver")
    except ValueError:  # pragma: no cover - platforms without fork (Windows)
        return mp.get_context("spawn")
    ctx.set_forkserver_preload(list(_PRELOAD))
    return ctx


def _watch_driver(conn: Connection) -> threading.Event:
    """Exit when the driver dies: the read end of this worker's result pipe, which only the
    driver holds, closes then, and the write end (watched through a duplicate, so that
    closing ``conn`` stops nothing) reports an error. The worker sets the returned event
    before it sends its result: the driver closes its end once it has read it, which is no
    reason to cut the worker's own exit short. (The worker's parent is the fork server, which
    stays while any of its workers runs, so the parent cannot tell.)"""
    fd = os.dup(conn.fileno())
    poller = select.poll()
    poller.register(fd, 0)  # POLLERR and POLLHUP are always reported
    sending = threading.Event()

    def watch() -> None:
        while True:
            for _, event in poller.poll(_DRIVER_POLL_S * 1000):
                if sending.is_set():
                    return
                if event & (select.POLLERR | select.POLLHUP):
                    os._exit(70)

    threading.Thread(target=watch, name="watch-driver", daemon=True).start()
    return sending


def _worker_main(conn: Connection, fn: Callable[..., Any], args: tuple) -> None:
    # Ctrl-C reaches the whole process group: let the driver alone handle it (it stops the
    # workers on shutdown) rather than every worker reporting a spurious failure.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    sending = _watch_driver(conn)
    numerics.apply()  # inherited from the driver: records them (see the module docstring)
    # The worker inherits its parent's start method (forkserver) as the default, so implicit
    # multiprocessing objects (e.g. tqdm's lock) would be semaphores registered with the
    # driver's resource tracker, which reports them as leaked at the driver's exit. With the
    # platform's "fork" default they are unlinked at once. (Code that starts processes here
    # names its context: the evaluation runner spawns, SB3's SubprocVecEnv uses forkserver.)
    if "fork" in mp.get_all_start_methods():
        mp.set_start_method("fork", force=True)
    try:
        payload: tuple[bool, Any] = (True, fn(*args))
    except BaseException:  # noqa: BLE001 - everything the call raised goes back as text
        payload = (False, traceback.format_exc())
    sys.stdout.flush()
    sys.stderr.flush()
    sending.set()
    try:
        conn.send(payload)
    except Exception:  # noqa: BLE001 - e.g. an unpicklable result
        conn.send((False, "the result could not be sent back to the driver:\n"
                   + traceback.format_exc()))
    conn.close()


def _describe_exit(exitcode: int | None) -> str:
    if exitcode is None:
        return "worker process vanished"
    if exitcode < 0:
        try:
            name = signal.Signals(-exitcode).name
        except ValueError:
            name = f"signal {-exitcode}"
        return f"worker process died (killed by {name}) before returning a result"
    return f"worker process exited with code {exitcode} before returning a result (see its stderr)"


@dataclass
class _Job:
    process: Any  # multiprocessing.context.ForkServerProcess (or SpawnProcess)
    conn: Connection


class LocalExecutor(Executor):
    """Runs each call in a fresh worker process (forked by a preloaded fork server), at most
    ``parallel`` at once.

    Args:
        parallel: calls to run at once (>= 1), e.g. the number of cores to use.

    Raises:
        ValueError: if ``parallel`` is not an integer >= 1.
    """

    def __init__(self, parallel: int) -> None:
        self.parallel = validate_parallel(parallel)
        check_main_guard()
        numerics.apply()  # the pins into the environment the workers inherit
        self._ctx = _context()
        self._queue: deque[tuple[Hashable, Callable[..., Any], tuple]] = deque()
        self._running: dict[Hashable, _Job] = {}

    @property
    def pending(self) -> int:
        return len(self._queue) + len(self._running)

    def submit(self, key: Hashable, fn: Callable[..., Any], *args: Any) -> None:
        if key in self._running or any(k == key for k, _, _ in self._queue):
            raise ValueError(f"key must be unique among calls in flight; {key!r} is in use")
        self._queue.append((key, fn, args))
        self._start_queued()

    def _start_queued(self) -> None:
        while self._queue and len(self._running) < self.parallel:
            key, fn, args = self._queue.popleft()
            recv, send = self._ctx.Pipe(duplex=False)
            # Not daemonic: a trial may start processes of its own (e.g. vectorised envs).
            proc = self._ctx.Process(
                target=_worker_main, args=(send, fn, args),
                name=f"bocurriculum-worker-{key}",
            )
            try:
                proc.start()
            except BaseException:
                recv.close()
                raise
            finally:
                send.close()  # the child holds its own copy; EOF here then means it is gone
            self._running[key] = _Job(proc, recv)

    def wait(self, timeout: float | None = None) -> list[Outcome]:
        if not self._running:
            return []
        handles = [h for job in self._running.values() for h in (job.conn, job.process.sentinel)]
        wait_any(handles, timeout)
        outcomes = []
        for key, job in list(self._running.items()):
            outcome = self._collect(key, job)
            if outcome is not None:
                outcomes.append(outcome)
                del self._running[key]
                self._reap(job)
        self._start_queued()
        return outcomes

    def _collect(self, key: Hashable, job: _Job) -> Outcome | None:
        """The outcome of a job that has ended, else None."""
        if job.conn.poll():
            try:
                ok, value = job.conn.recv()
                return Outcome(key, ok, value)
            except (EOFError, OSError):
                job.process.join(_EXIT_GRACE_S)
                return Outcome(key, False, _describe_exit(job.process.exitcode))
        if not job.process.is_alive():
            return Outcome(key, False, _describe_exit(job.process.exitcode))
        return None

    @staticmethod
    def _reap(job: _Job) -> None:
        job.conn.close()
        job.process.join(_EXIT_GRACE_S)
        if job.process.is_alive():  # lingering after its result, e.g. a non-daemon thread
            job.process.kill()
            job.process.join()
        job.process.close()

    def shutdown(self) -> None:
        self._queue.clear()
        for job in self._running.values():
            job.process.terminate()
        for job in self._running.values():
            job.conn.close()
            job.process.join(_EXIT_GRACE_S)
            if job.process.is_alive():
                job.process.kill()
                job.process.join()
        self._running.clear()
