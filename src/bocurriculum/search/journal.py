"""An SQLite journal of search trials that survives ``kill -9``.

Every write is one transaction in write-ahead-log mode with ``synchronous=FULL``, so a process
killed at any moment leaves the file at the last committed write: never corrupt, never half a
trial. The search driver is its only writer.

A trial moves ``pending -> running -> done``; a failed attempt sends it back to ``pending``
(or to ``failed`` once it has used its retries); a run interrupted mid-trial leaves it
``running``, and :meth:`Journal.requeue_running` puts it back to ``pending`` on resume.
"""

from __future__ import annotations

import json
import math
import numbers
import sqlite3
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from bocurriculum.errors import ResumeError

if TYPE_CHECKING:
    from typing_extensions import Self

PHASES = ("warmup", "bo")
STATUSES = ("pending", "running", "done", "failed")

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (
    key   TEXT PRIMARY KEY,
    value TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS trials (
    id        INTEGER PRIMARY KEY AUTOINCREMENT,
    phase     TEXT NOT NULL CHECK (phase IN ('warmup', 'bo')),
    point     TEXT NOT NULL,
    status    TEXT NOT NULL CHECK (status IN ('pending', 'running', 'done', 'failed')),
    attempts  INTEGER NOT NULL DEFAULT 0,
    failures  INTEGER NOT NULL DEFAULT 0,
    objective REAL,
    metrics   TEXT,
    artefacts TEXT,
    created   REAL NOT NULL,
    started   REAL,
    finished  REAL,
    duration  REAL,
    error     TEXT
);
"""

_CONFIG_KEY = "search_config"


class JournalConfigError(ResumeError, ValueError):
    """A journal was opened to resume a search with a different configuration."""


def _json_default(obj: Any) -> Any:
    # numpy arrays and scalars (curves, counters) without importing numpy here
    if hasattr(obj, "tolist"):
        return obj.tolist()
    if isinstance(obj, (set, frozenset, tuple)):
        return list(obj)
    if isinstance(obj, Path):
        return str(obj)
    return repr(obj)


def to_json(value: Any) -> str:
    """JSON text of ``value``; numpy values become lists/numbers, unknown objects their repr."""
    return json.dumps(value, default=_json_default, allow_nan=True, sort_keys=True)


@dataclass(frozen=True)
class TrialRecord:
    """One trial as stored in the journal.

    Attributes:
        id: trial id, 1-based, in order of creation.
        phase: ``"warmup"`` or ``"bo"``.
        point: the evaluated vector.
        status: ``"pending"``, ``"running"``, ``"done"`` or ``"failed"``.
        attempts: attempts started so far (including interrupted ones).
        failures: attempts that failed (the worker raised or died).
        objective: the score, once done.
        metrics: extra results of the last successful attempt (curves etc.).
        artefacts: paths of files the trial wrote, by name.
        created: creation time, seconds since the epoch.
        started: start of the latest attempt, seconds since the epoch.
        finished: end of the latest attempt, seconds since the epoch.
        duration: ``finished - started`` of the latest attempt, seconds.
        error: error text of the latest failed or interrupted attempt (kept after a later
            success, as a record of what happened).
    """

    id: int
    phase: str
    point: tuple[int, ...]
    status: str
    attempts: int
    failures: int
    objective: float | None
    metrics: dict[str, Any]
    artefacts: dict[str, Any]
    created: float
    started: float | None
    finished: float | None
    duration: float | None
    error: str | None

    def to_dict(self) -> dict[str, Any]:
        """The record as JSON-compatible builtins."""
        out = asdict(self)
        out["point"] = list(self.point)
        return out


class Journal:
    """The trials of one search, in an SQLite file.

    Args:
        path: file to open or create (its parent directory is created).

    Use as a context manager or call :meth:`close`.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # isolation_level=None: no implicit transactions; every write below is explicit.
        self._conn = sqlite3.connect(self.path, isolation_level=None, timeout=30.0)
        self._conn.row_factory = sqlite3.Row
        self._conn.execute("PRAGMA journal_mode=WAL")
        self._conn.execute("PRAGMA synchronous=FULL")
        with self._write():
            for statement in _SCHEMA.split(";"):
                if statement.strip():
                    self._conn.execute(statement)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Closes the file (idempotent)."""
        self._conn.close()

    def _write(self) -> _Transaction:
        return _Transaction(self._conn)

    # ------------------------------------------------------------------ meta

    def get_meta(self, key: str) -> Any:
        """The JSON value stored under ``key``, or ``None``."""
        row = self._conn.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return None if row is None else json.loads(row["value"])

    def set_meta(self, key: str, value: Any) -> None:
        """Stores a JSON-serialisable ``value`` under ``key`` (replacing any)."""
        with self._write():
            self._conn.execute(
                "INSERT OR REPLACE INTO meta (key, value) VALUES (?, ?)", (key, to_json(value))
            )

    def ensure_config(self, config: Mapping[str, Any]) -> None:
        """Stores the search configuration, or checks it against the stored one.

        Args:
            config: JSON-serialisable description of the search (optimiser settings,
                warm-up points, objective settings...).

        Raises:
            JournalConfigError: if the journal holds a different configuration; names the
                keys that differ and both values.
        """
        new = json.loads(to_json(dict(config)))
        old = self.get_meta(_CONFIG_KEY)
        if old is None:
            self.set_meta(_CONFIG_KEY, new)
            return
        if old != new:
            diffs = [
                f"{k}: journal has {old.get(k)!r}, this run has {new.get(k)!r}"
                for k in sorted(set(old) | set(new))
                if old.get(k) != new.get(k)
            ]
            raise JournalConfigError(
                f"journal {self.path} belongs to a search with a different configuration; "
                f"resuming needs the same settings ({'; '.join(diffs)}); rerun with the original "
                "settings or use a new output directory"
            )

    # ---------------------------------------------------------------- trials

    def add_trial(self, phase: str, point: Sequence[int]) -> int:
        """Adds a pending trial and returns its id.

        Raises:
            ValueError: if ``phase`` is not ``"warmup"`` or ``"bo"`` or ``point`` holds
                non-integers.
        """
        if phase not in PHASES:
            raise ValueError(f"phase must be one of {PHASES}; got {phase!r}")
        if not all(float(v).is_integer() for v in point):
            raise ValueError(f"point must hold integers; got {list(point)!r}")
        with self._write():
            cur = self._conn.execute(
                "INSERT INTO trials (phase, point, status, created) VALUES (?, ?, 'pending', ?)",
                (phase, json.dumps([int(v) for v in point]), time.time()),
            )
        return int(cur.lastrowid)  # type: ignore[arg-type]

    def mark_running(self, trial_id: int) -> int:
        """Starts an attempt of a pending trial; returns its attempt number (1-based)."""
        self._require(trial_id, ("pending",))
        with self._write():
            self._conn.execute(
                "UPDATE trials SET status = 'running', attempts = attempts + 1, started = ?, "
                "finished = NULL, duration = NULL WHERE id = ?",
                (time.time(), trial_id),
            )
        return self.get(trial_id).attempts

    def mark_done(
        self,
        trial_id: int,
        objective: float,
        metrics: Mapping[str, Any] | None = None,
        artefacts: Mapping[str, Any] | None = None,
    ) -> None:
        """Records the result of a running trial.

        Raises:
            ValueError: if ``objective`` is not a finite number or the trial is not running.
        """
        if isinstance(objective, bool) or not isinstance(objective, numbers.Real) \
                or not math.isfinite(objective):
            raise ValueError(f"objective must be a finite number; got {objective!r}")
        rec = self._require(trial_id, ("running",))
        now = time.time()
        with self._write():
            self._conn.execute(
                "UPDATE trials SET status = 'done', objective = ?, metrics = ?, artefacts = ?, "
                "finished = ?, duration = ? WHERE id = ?",
                (float(objective), to_json(dict(metrics or {})), to_json(dict(artefacts or {})),
                 now, now - (rec.started or now), trial_id),
            )

    def record_failure(self, trial_id: int, error: str, max_retries: int) -> bool:
        """Records a failed attempt of a running trial.

        The trial goes back to ``pending`` while it has failed at most ``max_retries`` times,
        else it becomes ``failed``.

        Returns:
            True if the trial may be retried.
        """
        rec = self._require(trial_id, ("running",))
        retry = rec.failures + 1 <= max_retries
        now = time.time()
        with self._write():
            self._conn.execute(
                "UPDATE trials SET status = ?, failures = failures + 1, error = ?, finished = ?, "
                "duration = ? WHERE id = ?",
                ("pending" if retry else "failed", str(error), now,
                 now - (rec.started or now), trial_id),
            )
        return retry

    def mark_failed(self, trial_id: int, error: str) -> None:
        """Marks a trial failed for good, whatever its state."""
        self._require(trial_id, STATUSES)
        with self._write():
            self._conn.execute(
                "UPDATE trials SET status = 'failed', error = ?, finished = ? WHERE id = ?",
                (str(error), time.time(), trial_id),
            )

    def requeue_running(self, reason: str = "interrupted: the search stopped mid-trial") -> list[int]:
        """Puts trials left ``running`` by a stopped search back to ``pending``.

        An interruption is not a failure: ``failures`` is unchanged. Returns their ids.
        """
        with self._write():
            ids = [r["id"] for r in self._conn.execute(
                "SELECT id FROM trials WHERE status = 'running' ORDER BY id")]
            self._conn.execute(
                "UPDATE trials SET status = 'pending', error = ? WHERE status = 'running'",
                (reason,),
            )
        return ids

    # --------------------------------------------------------------- queries

    def get(self, trial_id: int) -> TrialRecord:
        """The trial with this id.

        Raises:
            KeyError: if there is none.
        """
        row = self._conn.execute("SELECT * FROM trials WHERE id = ?", (trial_id,)).fetchone()
        if row is None:
            raise KeyError(f"no trial with id {trial_id} in journal {self.path}")
        return _record(row)

    def trials(self, status: str | None = None, phase: str | None = None) -> list[TrialRecord]:
        """All trials in id order, optionally only those of one status and/or phase."""
        query, args = "SELECT * FROM trials", []
        where = []
        if status is not None:
            if status not in STATUSES:
                raise ValueError(f"status must be one of {STATUSES}; got {status!r}")
            where.append("status = ?")
            args.append(status)
        if phase is not None:
            if phase not in PHASES:
                raise ValueError(f"phase must be one of {PHASES}; got {phase!r}")
            where.append("phase = ?")
            args.append(phase)
        if where:
            query += " WHERE " + " AND ".join(where)
        return [_record(r) for r in self._conn.execute(query + " ORDER BY id", args)]

    def completed(self) -> list[TrialRecord]:
        """Done trials in id order."""
        return self.trials(status="done")

    def _require(self, trial_id: int, statuses: Sequence[str]) -> TrialRecord:
        rec = self.get(trial_id)
        if rec.status not in statuses:
            raise ValueError(
                f"trial {trial_id} must be {' or '.join(statuses)} for this change; it is "
                f"{rec.status}"
            )
        return rec


class _Transaction:
    """``BEGIN IMMEDIATE`` ... ``COMMIT`` (or ``ROLLBACK`` on error) on one connection."""

    def __init__(self, conn: sqlite3.Connection) -> None:
        self._conn = conn

    def __enter__(self) -> None:
        self._conn.execute("BEGIN IMMEDIATE")

    def __exit__(self, exc_type: object, *rest: object) -> None:
        self._conn.execute("ROLLBACK" if exc_type is not None else "COMMIT")


def _record(row: sqlite3.Row) -> TrialRecord:
    return TrialRecord(
        id=row["id"],
        phase=row["phase"],
        point=tuple(json.loads(row["point"])),
        status=row["status"],
        attempts=row["attempts"],
        failures=row["failures"],
        objective=row["objective"],
        metrics=json.loads(row["metrics"]) if row["metrics"] else {},
        artefacts=json.loads(row["artefacts"]) if row["artefacts"] else {},
        created=row["created"],
        started=row["started"],
        finished=row["finished"],
        duration=row["duration"],
        error=row["error"],
    )
