"""Where trials run: local worker processes or Ray tasks, behind one small interface."""

from __future__ import annotations

from bocurriculum.executors.base import Executor, Outcome, validate_parallel
from bocurriculum.executors.local import LocalExecutor

EXECUTORS = ("local", "ray")

__all__ = ["EXECUTORS", "Executor", "LocalExecutor", "Outcome", "make_executor", "validate_parallel"]


def make_executor(name: str, parallel: int, ray_address: str | None = None,
                  env_vars: dict[str, str] | None = None) -> Executor:
    """Builds an executor by name.

    Args:
        name: ``"local"`` (worker processes on this machine) or ``"ray"`` (Ray tasks).
        parallel: calls to run at once (>= 1).
        ray_address: for ``"ray"`` only: a cluster address (``"auto"`` joins the cluster
            started on this node); None starts a local Ray.
        env_vars: for ``"ray"``: variables every worker starts with (local workers inherit
            the driver's environment instead).

    Returns:
        The executor; use it as a context manager to shut it down.

    Raises:
        ValueError: on an unknown name, invalid ``parallel``, or ``ray_address`` given to
            the local executor.
        ImportError: for ``"ray"`` when Ray is not installed.
    """
    if name not in EXECUTORS:
        raise ValueError(f"executor must be one of {EXECUTORS}; got {name!r}")
    validate_parallel(parallel)
    if name == "local":
        if ray_address is not None:
            raise ValueError(
                f"ray_address is only used by the ray executor; got {ray_address!r} with "
                "executor 'local'; drop it or choose executor 'ray'"
            )
        return LocalExecutor(parallel)
    from bocurriculum.executors.ray import RayExecutor  # imports ray only when asked for

    return RayExecutor(parallel, address=ray_address, env_vars=env_vars)
