"""An SQLite journal of search trials that survives ``kill -9``.

Every write is one transaction in write-ahead-log mode with ``synchronous=FULL``, so a process
killed at any moment leaves the file at the last committed write: never corrupt, never half a
trial. The search driver is its only writer.

A trial is one point (a curriculum) trained with one or more seeds. Each seed is a *run*, the
unit of work an executor runs, with a life of its own: ``pending -> running -> done``; a
failed attempt sends it back to ``pending`` (or to ``failed`` once it has used its retries);
a search killed mid-run leaves it ``running``, and :meth:`Journal.requeue_running` puts it
back to ``pending`` on resume. A trial is ``pending`` until one of its runs starts,
``running`` while any is unfinished, ``done`` when all are done (its objective is the mean
over its seeds, stored with its standard error) and ``failed`` when one of them failed for
good.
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

# "random" and "random-confirm": the random-search baseline's trials and the confirmation of
# its candidates (schema 3; a schema-2 journal is migrated in place on opening).
PHASES = ("warmup", "bo", "confirm", "random", "random-confirm", "race", "random-race")
SCHEMA_VERSION = 4
STATUSES = ("pending", "running", "done", "failed")

_TRIALS_TABLE = """
CREATE TABLE IF NOT EXISTS {name} (
    id        INTEGER PRIMARY KEY AUTOINCREMENT,
    phase     TEXT NOT NULL CHECK (phase IN ({phases})),
    point     TEXT NOT NULL,
    seeds     TEXT NOT NULL,
    status    TEXT NOT NULL CHECK (status IN ('pending', 'running', 'done', 'failed')),
    objective REAL,
    stderr    REAL,
    created   REAL NOT NULL,
    finished  REAL,
    error     TEXT
)"""

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (
    key   TEXT PRIMARY KEY,
    value TEXT NOT NULL
);
""" + _TRIALS_TABLE.format(name="trials", phases=", ".join(f"'{p}'" for p in PHASES)) + """;
CREATE TABLE IF NOT EXISTS runs (
    trial     INTEGER NOT NULL REFERENCES trials (id),
    seed      INTEGER NOT NULL,
    status    TEXT NOT NULL CHECK (status IN ('pending', 'running', 'done', 'failed')),
    attempts  INTEGER NOT NULL DEFAULT 0,
    failures  INTEGER NOT NULL DEFAULT 0,
    value     REAL,
    metrics   TEXT,
    artefacts TEXT,
    started   REAL,
    finished  REAL,
    duration  REAL,
    error     TEXT,
    PRIMARY KEY (trial, seed)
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
class RunRecord:
    """One seed of a trial as stored in the journal.

    Attributes:
        trial: the trial's id.
        seed: the training seed.
        status: ``"pending"``, ``"running"``, ``"done"`` or ``"failed"``.
        attempts: attempts started so far (including interrupted ones).
        failures: attempts that failed (the worker raised or died).
        value: the score of this seed, once done.
        metrics: extra results of the successful attempt (curves etc.).
        artefacts: paths of files the run wrote, by name.
        started: start of the latest attempt, seconds since the epoch.
        finished: end of the latest attempt, seconds since the epoch.
        duration: ``finished - started`` of the latest attempt, seconds.
        error: error text of the latest failed or interrupted attempt (kept after a later
            success, as a record of what happened).
    """

    trial: int
    seed: int
    status: str
    attempts: int
    failures: int
    value: float | None
    metrics: dict[str, Any]
    artefacts: dict[str, Any]
    started: float | None
    finished: float | None
    duration: float | None
    error: str | None

    def to_dict(self) -> dict[str, Any]:
        """The record as JSON-compatible builtins."""
        return asdict(self)


@dataclass(frozen=True)
class TrialRecord:
    """One trial (a point trained with one or more seeds) as stored in the journal.

    Attributes:
        id: trial id, 1-based, in order of creation.
        phase: one of :data:`PHASES` (``"warmup"``, ``"bo"``, ``"confirm"``, ``"random"``,
            ``"random-confirm"``).
        point: the evaluated vector.
        seeds: its training seeds.
        status: ``"pending"``, ``"running"``, ``"done"`` or ``"failed"``.
        objective: the mean of its seeds' values, once done.
        stderr: standard error of that mean (``sd / sqrt(n)``; 0 for one seed), once done.
        runs: its runs, in seed order.
        created: creation time, seconds since the epoch.
        finished: when it became done or failed, seconds since the epoch.
        error: error text of the run that failed it for good, or of the latest failed or
            interrupted attempt.
    """

    id: int
    phase: str
    point: tuple[int, ...]
    seeds: tuple[int, ...]
    status: str
    objective: float | None
    stderr: float | None
    runs: tuple[RunRecord, ...]
    created: float
    finished: float | None
    error: str | None

    @property
    def values(self) -> tuple[float, ...]:
        """The values of its done runs, in seed order."""
        return tuple(r.value for r in self.runs if r.status == "done" and r.value is not None)

    @property
    def attempts(self) -> int:
        """Attempts started over all its runs."""
        return sum(r.attempts for r in self.runs)

    @property
    def failures(self) -> int:
        """Failed attempts over all its runs."""
        return sum(r.failures for r in self.runs)

    @property
    def duration(self) -> float | None:
        """Summed duration of its runs' latest attempts, seconds (None before any ends)."""
        ds = [r.duration for r in self.runs if r.duration is not None]
        return sum(ds) if ds else None

    @property
    def artefacts(self) -> dict[str, Any]:
        """The artefacts of its first run (by seed), for one-seed consumers."""
        return dict(self.runs[0].artefacts) if self.runs else {}

    @property
    def metrics(self) -> dict[str, Any]:
        """The metrics of its first run (by seed)."""
        return dict(self.runs[0].metrics) if self.runs else {}

    def to_dict(self) -> dict[str, Any]:
        """The record as JSON-compatible builtins."""
        out = asdict(self)
        out["point"] = list(self.point)
        out["seeds"] = list(self.seeds)
        out["runs"] = [r.to_dict() for r in self.runs]
        return out


class Journal:
    """The trials of one search, in an SQLite file.

    Args:
        path: file to open or create (its parent directory is created).
        read_only: open an existing journal for reading only (it must exist; nothing is
            written, so this works beside the search that writes it).

    Use as a context manager or call :meth:`close`.
    """

    def __init__(self, path: str | Path, read_only: bool = False) -> None:
        self.path = Path(path)
        fix = "move it away or use a new output directory"
        if read_only:  # a look at a running or finished search that changes nothing
            try:
                self._conn = sqlite3.connect(f"{self.path.resolve().as_uri()}?mode=ro",
                                             uri=True, isolation_level=None, timeout=30.0)
                self._conn.row_factory = sqlite3.Row
                self._conn.execute("SELECT count(*) FROM trials").fetchone()
            except sqlite3.Error as err:
                raise ResumeError(f"cannot read the search journal {self.path} ({err})"
                                  ) from err
            return
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            # isolation_level=None: no implicit transactions; every write below is explicit.
            self._conn = sqlite3.connect(self.path, isolation_level=None, timeout=30.0)
        except (OSError, sqlite3.Error) as err:
            raise ResumeError(f"cannot open the search journal {self.path} ({err}); make its "
                              "directory writable or use a new output directory") from err
        self._conn.row_factory = sqlite3.Row
        try:
            # Read before any write: a file of another program is refused untouched, and a
            # damaged one is found here rather than at some later query.
            tables = {r["name"] for r in self._conn.execute(
                "SELECT name FROM sqlite_master WHERE type = 'table'")}
            check = [r[0] for r in self._conn.execute("PRAGMA quick_check")]
            if check != ["ok"]:
                raise sqlite3.DatabaseError(f"integrity check: {'; '.join(check[:3])}")
            if tables and not tables & {"meta", "trials", "runs"}:
                self._conn.close()
                raise ResumeError(
                    f"{self.path} is an SQLite file of another program (tables "
                    f"{', '.join(sorted(tables)[:5])}), not a search journal; {fix}"
                )
            self._conn.execute("PRAGMA journal_mode=WAL")
            self._conn.execute("PRAGMA synchronous=FULL")
            columns = {r["name"] for r in self._conn.execute("PRAGMA table_info(trials)")}
        except sqlite3.DatabaseError as err:
            self._conn.close()
            raise ResumeError(
                f"{self.path} is not a readable search journal ({err}); {fix}"
            ) from err
        if columns and "seeds" not in columns:
            self._conn.close()
            raise ResumeError(
                f"{self.path} was written by an older bocurriculum (journal schema 1, one seed "
                "per trial); its trials cannot be resumed by this version: use a new output "
                "directory"
            )
        with self._write():
            for statement in _SCHEMA.split(";"):
                if statement.strip():
                    self._conn.execute(statement)
            self._conn.execute("INSERT OR IGNORE INTO meta (key, value) VALUES ('schema', ?)",
                               (str(SCHEMA_VERSION),))
        self._migrate()

    def _migrate(self) -> None:
        """Schema 2 -> 3 -> 4: the trials table gains the random-search phases, then the
        races' (``race``, ``random-race``). SQLite cannot
        alter a CHECK, so the table is rebuilt (new table, copy, drop, rename) in one
        transaction: a kill leaves the old journal or the new one."""
        sql = self._conn.execute(
            "SELECT sql FROM sqlite_master WHERE type = 'table' AND name = 'trials'").fetchone()
        if sql is None or all(f"'{p}'" in sql[0] for p in PHASES):
            return
        with self._write():
            self._conn.execute(_TRIALS_TABLE.format(
                name="trials_new", phases=", ".join(f"'{p}'" for p in PHASES)))
            self._conn.execute("INSERT INTO trials_new SELECT * FROM trials")
            self._conn.execute("DROP TABLE trials")
            self._conn.execute("ALTER TABLE trials_new RENAME TO trials")
            self._conn.execute("UPDATE meta SET value = ? WHERE key = 'schema'",
                               (str(SCHEMA_VERSION),))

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

    def add_trial(self, phase: str, point: Sequence[int], seeds: Sequence[int] = (0,)) -> int:
        """Adds a pending trial with one pending run per seed and returns its id.

        Raises:
            ValueError: if ``phase`` is not one of :data:`PHASES`, ``point`` holds
                non-integers or ``seeds`` is empty or holds repeated or non-integer seeds.
        """
        if phase not in PHASES:
            raise ValueError(f"phase must be one of {PHASES}; got {phase!r}")
        if not all(float(v).is_integer() for v in point):
            raise ValueError(f"point must hold integers; got {list(point)!r}")
        seeds = list(seeds)
        if (not seeds or len(set(seeds)) != len(seeds)
                or not all(isinstance(v, numbers.Integral) and not isinstance(v, bool)
                           for v in seeds)):
            raise ValueError(f"seeds must be distinct integers, at least one; got {seeds!r}")
        with self._write():
            cur = self._conn.execute(
                "INSERT INTO trials (phase, point, seeds, status, created) "
                "VALUES (?, ?, ?, 'pending', ?)",
                (phase, json.dumps([int(v) for v in point]), json.dumps([int(v) for v in seeds]),
                 time.time()),
            )
            trial_id = int(cur.lastrowid)  # type: ignore[arg-type]
            self._conn.executemany(
                "INSERT INTO runs (trial, seed, status) VALUES (?, ?, 'pending')",
                [(trial_id, int(v)) for v in seeds],
            )
        return trial_id

    def mark_running(self, trial_id: int, seed: int) -> int:
        """Starts an attempt of a pending run; returns its attempt number (1-based)."""
        self._require_run(trial_id, seed, ("pending",))
        with self._write():
            self._conn.execute(
                "UPDATE runs SET status = 'running', attempts = attempts + 1, started = ?, "
                "finished = NULL, duration = NULL WHERE trial = ? AND seed = ?",
                (time.time(), trial_id, seed),
            )
            self._conn.execute(
                "UPDATE trials SET status = 'running' WHERE id = ? AND status = 'pending'",
                (trial_id,),
            )
        return self.run(trial_id, seed).attempts

    def mark_done(
        self,
        trial_id: int,
        seed: int,
        value: float,
        metrics: Mapping[str, Any] | None = None,
        artefacts: Mapping[str, Any] | None = None,
    ) -> bool:
        """Records the result of a running run; when it is the trial's last, the trial is done
        with the mean and standard error of its seeds' values.

        Returns:
            True if this completed the trial.

        Raises:
            ValueError: if ``value`` is not a finite number or the run is not running.
        """
        if isinstance(value, bool) or not isinstance(value, numbers.Real) \
                or not math.isfinite(value):
            raise ValueError(f"value must be a finite number; got {value!r}")
        rec = self._require_run(trial_id, seed, ("running",))
        now = time.time()
        with self._write():
            self._conn.execute(
                "UPDATE runs SET status = 'done', value = ?, metrics = ?, artefacts = ?, "
                "finished = ?, duration = ? WHERE trial = ? AND seed = ?",
                (float(value), to_json(dict(metrics or {})), to_json(dict(artefacts or {})),
                 now, now - (rec.started or now), trial_id, seed),
            )
            rows = self._conn.execute(
                "SELECT status, value FROM runs WHERE trial = ? ORDER BY seed", (trial_id,)
            ).fetchall()
            complete = all(r["status"] == "done" for r in rows)
            if complete:
                values = [r["value"] for r in rows]
                mean = math.fsum(values) / len(values)
                stderr = 0.0
                if len(values) > 1:
                    var = math.fsum((v - mean) ** 2 for v in values) / (len(values) - 1)
                    stderr = math.sqrt(var / len(values))
                self._conn.execute(
                    "UPDATE trials SET status = 'done', objective = ?, stderr = ?, "
                    "finished = ? WHERE id = ? AND status != 'failed'",
                    (mean, stderr, now, trial_id),
                )
        return complete

    def record_failure(self, trial_id: int, seed: int, error: str, max_retries: int) -> bool:
        """Records a failed attempt of a running run.

        The run goes back to ``pending`` while it has failed at most ``max_retries`` times,
        else it and its trial become ``failed``.

        Returns:
            True if the run may be retried.
        """
        rec = self._require_run(trial_id, seed, ("running",))
        retry = rec.failures + 1 <= max_retries
        now = time.time()
        with self._write():
            self._conn.execute(
                "UPDATE runs SET status = ?, failures = failures + 1, error = ?, finished = ?, "
                "duration = ? WHERE trial = ? AND seed = ?",
                ("pending" if retry else "failed", str(error), now,
                 now - (rec.started or now), trial_id, seed),
            )
            if retry:
                self._conn.execute("UPDATE trials SET error = ? WHERE id = ?",
                                   (str(error), trial_id))
            else:
                self._conn.execute(
                    "UPDATE trials SET status = 'failed', error = ?, finished = ? WHERE id = ?",
                    (f"seed {seed}: {error}", now, trial_id),
                )
        return retry

    def mark_failed(self, trial_id: int, error: str) -> None:
        """Marks a trial failed for good, whatever its state (its unfinished runs too)."""
        self._require(trial_id, STATUSES)
        now = time.time()
        with self._write():
            self._conn.execute(
                "UPDATE trials SET status = 'failed', error = ?, finished = ? WHERE id = ?",
                (str(error), now, trial_id),
            )
            self._conn.execute(
                "UPDATE runs SET status = 'failed', error = ?, finished = ? "
                "WHERE trial = ? AND status IN ('pending', 'running')",
                (str(error), now, trial_id),
            )

    def requeue_running(self, reason: str = "interrupted: the search stopped mid-run"
                        ) -> list[tuple[int, int]]:
        """Puts runs left ``running`` by a stopped search back to ``pending``.

        An interruption is not a failure: ``failures`` is unchanged. Returns their
        ``(trial, seed)`` pairs.
        """
        with self._write():
            keys = [(r["trial"], r["seed"]) for r in self._conn.execute(
                "SELECT trial, seed FROM runs WHERE status = 'running' ORDER BY trial, seed")]
            self._conn.execute(
                "UPDATE runs SET status = 'pending', error = ? WHERE status = 'running'",
                (reason,),
            )
        return keys

    # --------------------------------------------------------------- queries

    def get(self, trial_id: int) -> TrialRecord:
        """The trial with this id.

        Raises:
            KeyError: if there is none.
        """
        row = self._conn.execute("SELECT * FROM trials WHERE id = ?", (trial_id,)).fetchone()
        if row is None:
            raise KeyError(f"no trial with id {trial_id} in journal {self.path}")
        return _record(row, self._runs_of([trial_id]).get(trial_id, []))

    def run(self, trial_id: int, seed: int) -> RunRecord:
        """The run of this trial and seed.

        Raises:
            KeyError: if there is none.
        """
        row = self._conn.execute("SELECT * FROM runs WHERE trial = ? AND seed = ?",
                                 (trial_id, seed)).fetchone()
        if row is None:
            raise KeyError(f"no run of trial {trial_id} with seed {seed} in journal {self.path}")
        return _run_record(row)

    def _runs_of(self, ids: Sequence[int] | None = None) -> dict[int, list[RunRecord]]:
        query = "SELECT * FROM runs"
        args: list[Any] = []
        if ids is not None:
            query += f" WHERE trial IN ({','.join('?' * len(ids))})"
            args = list(ids)
        out: dict[int, list[RunRecord]] = {}
        for r in self._conn.execute(query + " ORDER BY trial, seed", args):
            out.setdefault(r["trial"], []).append(_run_record(r))
        return out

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
        rows = self._conn.execute(query + " ORDER BY id", args).fetchall()
        runs = self._runs_of()
        return [_record(r, runs.get(r["id"], [])) for r in rows]

    def runs(self, status: str | None = None) -> list[RunRecord]:
        """All runs in (trial, seed) order, optionally only those of one status."""
        if status is not None and status not in STATUSES:
            raise ValueError(f"status must be one of {STATUSES}; got {status!r}")
        return [r for rs in self._runs_of().values() for r in rs
                if status is None or r.status == status]

    def completed(self, phase: str | None = None) -> list[TrialRecord]:
        """Done trials in id order (optionally of one phase)."""
        return self.trials(status="done", phase=phase)

    def _require(self, trial_id: int, statuses: Sequence[str]) -> TrialRecord:
        rec = self.get(trial_id)
        if rec.status not in statuses:
            raise ValueError(
                f"trial {trial_id} must be {' or '.join(statuses)} for this change; it is "
                f"{rec.status}"
            )
        return rec

    def _require_run(self, trial_id: int, seed: int, statuses: Sequence[str]) -> RunRecord:
        rec = self.run(trial_id, seed)
        if rec.status not in statuses:
            raise ValueError(
                f"run (trial {trial_id}, seed {seed}) must be {' or '.join(statuses)} for this "
                f"change; it is {rec.status}"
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


def _run_record(row: sqlite3.Row) -> RunRecord:
    return RunRecord(
        trial=row["trial"],
        seed=row["seed"],
        status=row["status"],
        attempts=row["attempts"],
        failures=row["failures"],
        value=row["value"],
        metrics=json.loads(row["metrics"]) if row["metrics"] else {},
        artefacts=json.loads(row["artefacts"]) if row["artefacts"] else {},
        started=row["started"],
        finished=row["finished"],
        duration=row["duration"],
        error=row["error"],
    )


def _record(row: sqlite3.Row, runs: Sequence[RunRecord]) -> TrialRecord:
    return TrialRecord(
        id=row["id"],
        phase=row["phase"],
        point=tuple(json.loads(row["point"])),
        seeds=tuple(json.loads(row["seeds"])),
        status=row["status"],
        objective=row["objective"],
        stderr=row["stderr"],
        runs=tuple(runs),
        created=row["created"],
        finished=row["finished"],
        error=row["error"],
    )
