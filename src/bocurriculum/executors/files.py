"""The transport of a run's result files between a worker and the driver.

A worker may share no filesystem with the driver (a multi-node Ray cluster), so a finished
run's result files travel back as bytes keyed by their path under the driver's root:
:func:`shipped_files` packs them in the worker, :func:`write_files` writes them in the
driver. Every step of the study that trains (search trials, the final comparison's runs)
uses these two, and nothing else moves result files.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from pathlib import Path

from bocurriculum.utils import write_bytes_atomic

logger = logging.getLogger(__name__)

#: What a run sends back to the driver: enough to evaluate it and to report on it.
SHIPPED_FILES = ("model_best.zip", "model_final.zip", "summary.json", "config.json",
                 "curriculum.json", "episodes.csv", "evaluations.csv", "switches.json")


def shipped_files(run_dir: Path, root: Path) -> dict[str, bytes]:
    """The :data:`SHIPPED_FILES` of a finished run, keyed by their path relative to ``root``:
    what a worker returns so that a driver without a shared filesystem gets the results
    (written there by :func:`write_files`)."""
    return {str((run_dir / name).relative_to(root)): (run_dir / name).read_bytes()
            for name in SHIPPED_FILES if (run_dir / name).exists()}


def write_files(root: str | Path | None, files: Mapping[str, bytes]) -> None:
    """Write a run's returned files under ``root`` (each atomically, skipping identical ones;
    ``summary.json`` files last, since they mark a run finished)."""
    if not files:
        return
    if root is None:
        logger.warning("a run returned %d files but no root to write them under", len(files))
        return
    root = Path(root).resolve()
    for rel, data in sorted(files.items(), key=lambda kv: Path(kv[0]).name == "summary.json"):
        path = (root / rel).resolve()
        if root not in path.parents or not isinstance(data, (bytes, bytearray)):
            raise ValueError(f"returned file {rel!r} must be bytes at a path inside {root}")
        if path.exists() and path.stat().st_size == len(data) and path.read_bytes() == data:
            continue  # the worker shares this filesystem: already in place
        path.parent.mkdir(parents=True, exist_ok=True)
        write_bytes_atomic(path, data)
