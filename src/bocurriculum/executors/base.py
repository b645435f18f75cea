"""What every executor offers: run ``fn(*args)`` somewhere, report each result once.

The search loop talks only to this interface, so it runs the same on local worker processes
and on a Ray cluster. An executor never retries: a failed call is reported, and the caller
decides (the search loop retries, so its journal counts every attempt).
"""

from __future__ import annotations

import numbers
from abc import ABC, abstractmethod
from collections.abc import Callable, Hashable
from typing import TYPE_CHECKING, Any, NamedTuple

if TYPE_CHECKING:
    from typing_extensions import Self


class Outcome(NamedTuple):
    """The end of one submitted call.

    Attributes:
        key: the key it was submitted with.
        ok: True if ``fn`` returned; False if it raised or its worker died.
        value: the return value when ``ok``, else a text saying what went wrong (traceback,
            or how the worker died).
    """

    key: Hashable
    ok: bool
    value: Any


def validate_parallel(parallel: int) -> int:
    """Checks the number of calls to run at once (an integer >= 1)."""
    if isinstance(parallel, bool) or not isinstance(parallel, numbers.Integral) or parallel < 1:
        raise ValueError(f"parallel must be an integer >= 1 (calls run at once); got {parallel!r}")
    return int(parallel)


class Executor(ABC):
    """Runs submitted calls, at most ``parallel`` at once, and hands back their outcomes.

    Calls beyond ``parallel`` wait in a queue. ``fn`` and ``args`` must be picklable (``fn`` a
    module-level function or a picklable callable object). Use as a context manager or call
    :meth:`shutdown`.
    """

    parallel: int
    #: Whether a study probes the workers' numerics fingerprints before any work
    #: (:meth:`probe_all`); where starting a worker is dear (Ray: a fresh process per call),
    #: the study compares the fingerprints its results carry instead.
    probe_before_work: bool = True

    @abstractmethod
    def submit(self, key: Hashable, fn: Callable[..., Any], *args: Any) -> None:
        """Queues ``fn(*args)`` under ``key``, unique among calls not yet reported.

        Raises:
            ValueError: if ``key`` is already in use.
        """

    @abstractmethod
    def wait(self, timeout: float | None = None) -> list[Outcome]:
        """Waits until at least one call ends, or ``timeout`` seconds pass.

        Args:
            timeout: seconds to wait at most; ``None`` waits as long as a call is pending.

        Returns:
            The outcomes of all calls that ended and were not reported before; empty on
            timeout or when nothing is pending.
        """

    @property
    @abstractmethod
    def pending(self) -> int:
        """Number of submitted calls not yet reported by :meth:`wait`."""

    @abstractmethod
    def shutdown(self) -> None:
        """Stops running calls, drops queued ones, frees the workers (idempotent)."""

    def probe_all(self, fn: Callable[..., Any], *args: Any) -> list[Any]:
        """``fn(*args)`` once on every kind of place this executor runs calls (here: one
        worker, since all are alike), before any other call; its return values. Used to
        compare the workers' numerics fingerprints before a study trains anything.

        Raises:
            RuntimeError: if a probe fails.
        """
        key = ("probe", id(fn))
        self.submit(key, fn, *args)
        while True:
            for outcome in self.wait(timeout=None):
                if outcome.key == key:
                    if not outcome.ok:
                        raise RuntimeError(f"probing the workers failed:\n{outcome.value}")
                    return [outcome.value]

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.shutdown()
