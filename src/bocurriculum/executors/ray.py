"""Ray executor: each call is a Ray core task, on a local Ray or on an existing cluster.

The only module of the package that imports ``ray`` (an optional extra:
``pip install bocurriculum[ray]``). Tasks have ``max_retries=0``: the search loop does the
retries, so its journal records every attempt. ``max_calls=1`` gives each task a fresh worker
process, as the local executor does, so no state or leaked memory carries from one trial to
the next.
"""

from __future__ import annotations

import contextlib
import math
import numbers
import socket
from collections.abc import Callable, Hashable
from typing import Any

from bocurriculum.errors import ClusterError
from bocurriculum.executors.base import Executor, Outcome, validate_parallel

ADDRESS_TIMEOUT = 10.0
"""Seconds a ``host:port`` Ray address gets to accept a connection before it is refused."""


#: Seconds the fingerprint probe of the cluster's nodes may take (a worker's start-up).
PROBE_TIMEOUT = 300.0


def _import_ray() -> Any:
    try:
        import ray
    except ImportError as exc:
        raise ImportError(
            "the ray executor needs Ray, an optional dependency: pip install bocurriculum[ray]"
        ) from exc
    return ray


def check_address(address: str, timeout: float = ADDRESS_TIMEOUT) -> None:
    """Fail fast when nothing listens at a ``host:port`` (or ``ray://host:port``) address:
    ``ray.init`` itself retries for minutes. Other forms (``auto``) are left to Ray.

    Raises:
        ClusterError: if no connection opens within ``timeout`` seconds; names the address.
    """
    target = address.removeprefix("ray://")
    host, sep, port = target.rpartition(":")
    if not sep or not host or not port.isdigit():
        return
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout):
            pass
    except (OSError, OverflowError) as exc:
        if isinstance(exc, TimeoutError):
            reason = f"no answer within {timeout:g} s"
        else:
            reason = getattr(exc, "strerror", None) or str(exc)
        raise ClusterError(
            f"no Ray cluster answers at --ray-address {address} ({reason}); start one there "
            f"with `ray start --head --port={port}`, fix the address, or leave it out to start "
            "a local Ray"
        ) from exc


def _call(fn: Callable[..., Any], *args: Any) -> Any:
    """A task: ``fn(*args)`` in a worker whose numerics are pinned first (the worker started
    with the pins of its ``runtime_env``; :func:`bocurriculum.numerics.apply` records them)."""
    from bocurriculum import numerics

    numerics.apply()
    return fn(*args)


def _positive(name: str, value: Any, allow_zero: bool = False) -> float:
    ok = (isinstance(value, numbers.Real) and not isinstance(value, bool)
          and math.isfinite(value) and (value >= 0 if allow_zero else value > 0))
    if not ok:
        rule = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be a finite number {rule}; got {value!r}")
    return float(value)


class RayExecutor(Executor):
    """Runs each call as a Ray task, at most ``parallel`` at once.

    If Ray is already initialised in this process it is used as it is (and left running at
    shutdown). Otherwise ``address`` given: ``ray.init(address=address)`` joins that cluster
    (``"auto"``: the one started on this node with ``ray start``); ``address`` None: a local
    Ray starts with ``num_cpus = ceil(parallel * num_cpus_per_trial)`` and no dashboard, and
    is stopped at shutdown.

    Args:
        parallel: calls to run at once (>= 1).
        address: Ray cluster address, or None for a local Ray.
        num_cpus_per_trial: CPUs Ray reserves for each task (> 0).
        num_gpus_per_trial: GPUs Ray reserves for each task (>= 0).
        env_vars: environment variables every task's worker process starts with (the
            numerics pins of :func:`bocurriculum.numerics.environment`), on every node.

    Raises:
        ImportError: if Ray is not installed.
        ValueError: on invalid arguments.
    """

    probe_before_work = False  # a probe costs every node a worker start; results are checked

    def __init__(
        self,
        parallel: int,
        address: str | None = None,
        num_cpus_per_trial: float = 1.0,
        num_gpus_per_trial: float = 0.0,
        env_vars: dict[str, str] | None = None,
    ) -> None:
        self.parallel = validate_parallel(parallel)
        if address is not None and (not isinstance(address, str) or not address):
            raise ValueError(f"address must be None or a non-empty string; got {address!r}")
        cpus = _positive("num_cpus_per_trial", num_cpus_per_trial)
        gpus = _positive("num_gpus_per_trial", num_gpus_per_trial, allow_zero=True)
        ray = self._ray = _import_ray()
        self._owns_ray = not ray.is_initialized()
        if self._owns_ray:
            if address is not None:
                check_address(address)
                try:
                    ray.init(address=address)
                except ConnectionError as exc:  # e.g. "auto" with no cluster on this node
                    raise ClusterError(f"cannot join the Ray cluster at --ray-address "
                                       f"{address}: {exc}") from exc
            else:
                # "local": always a new local Ray, even when a cluster runs on this machine
                ray.init(address="local", num_cpus=math.ceil(self.parallel * cpus),
                         include_dashboard=False)
        self._cpus = cpus
        options = {"runtime_env": {"env_vars": dict(env_vars)}} if env_vars else {}
        self._task = ray.remote(num_cpus=cpus, num_gpus=gpus, max_retries=0, max_calls=1,
                                **options)(_call)
        self._queue: list[tuple[Hashable, Callable[..., Any], tuple]] = []
        self._running: dict[Any, Hashable] = {}  # ObjectRef -> key

    @property
    def pending(self) -> int:
        return len(self._queue) + len(self._running)

    def submit(self, key: Hashable, fn: Callable[..., Any], *args: Any) -> None:
        if key in self._running.values() or any(k == key for k, _, _ in self._queue):
            raise ValueError(f"key must be unique among calls in flight; {key!r} is in use")
        self._queue.append((key, fn, args))
        self._start_queued()

    def _start_queued(self) -> None:
        while self._queue and len(self._running) < self.parallel:
            key, fn, args = self._queue.pop(0)
            self._running[self._task.remote(fn, *args)] = key

    def wait(self, timeout: float | None = None) -> list[Outcome]:
        if not self._running:
            return []
        ray = self._ray
        refs = list(self._running)
        ready, _ = ray.wait(refs, num_returns=1, timeout=timeout)
        if ready:
            ready, _ = ray.wait(refs, num_returns=len(refs), timeout=0)
        outcomes = []
        for ref in ready:
            key = self._running.pop(ref)
            try:
                outcomes.append(Outcome(key, True, ray.get(ref)))
            except ray.exceptions.RayTaskError as exc:  # fn raised: str() holds its traceback
                outcomes.append(Outcome(key, False, str(exc)))
            except ray.exceptions.RayError as exc:  # worker died, node lost, task cancelled
                outcomes.append(Outcome(key, False, f"{type(exc).__name__}: {exc}"))
        self._start_queued()
        return outcomes

    def probe_all(self, fn: Callable[..., Any], *args: Any) -> list[Any]:
        """``fn(*args)`` once on every alive node that can run a call (one with at least
        ``num_cpus_per_trial`` CPUs: a head started with no CPUs trains nothing), pinned to
        it and reserving nothing (so it never waits behind queued calls), so that a node
        whose numbers would differ is found before anything trains."""
        ray = self._ray
        from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

        nodes = [n["NodeID"] for n in ray.nodes() if n.get("Alive")
                 and n.get("Resources", {}).get("CPU", 0) >= self._cpus]
        refs = [self._task.options(
                    num_cpus=0,
                    scheduling_strategy=NodeAffinitySchedulingStrategy(node_id=node, soft=False),
                ).remote(fn, *args) for node in nodes]
        try:
            return ray.get(refs, timeout=PROBE_TIMEOUT)
        except (ray.exceptions.RayError, TimeoutError) as exc:
            raise RuntimeError(f"probing the cluster's nodes failed: {exc!r}") from exc

    def shutdown(self) -> None:
        self._queue.clear()
        for ref in self._running:
            with contextlib.suppress(Exception):  # already finished, or the cluster is gone
                self._ray.cancel(ref, force=True)
        self._running.clear()
        if self._owns_ray and self._ray.is_initialized():
            self._ray.shutdown()
        self._owns_ray = False
