"""The search journal as an Optuna study, for optuna-dashboard and Optuna's own plots.

:func:`export_optuna` copies every trial of a journal (:mod:`bocurriculum.search.journal`)
into an Optuna RDB storage (an SQLite file), one Optuna trial per journal trial: its point as
integer parameters, its objective (the mean over its seeds) as the value, its state, and its
phase, seeds and per-seed values as user attributes. The export is a snapshot: it reads the
journal without changing it (also while the search runs) and never writes to it again.

Optuna is an optional extra (``pip install "bocurriculum[optuna]"``), imported only here,
when an export is asked.
"""

from __future__ import annotations

import datetime as dt
import math
import sqlite3
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from bocurriculum.artefacts import StudyLayout
from bocurriculum.errors import ConfigError, MissingExtraError, OutputError
from bocurriculum.search.journal import Journal, TrialRecord

#: The Optuna trial state of each journal status (a pending trial has started no run).
STATES = {"pending": "WAITING", "running": "RUNNING", "done": "COMPLETE", "failed": "FAIL"}

#: What an Optuna storage file holds besides its studies (one of these marks a file as one).
_OPTUNA_TABLES = {"studies", "version_info", "alembic_version"}


def _optuna():
    try:
        import optuna
    except ImportError as err:
        raise MissingExtraError(
            "exporting to Optuna needs Optuna, an optional extra that is not installed: run "
            "pip install \"bocurriculum[optuna]\" (or pip install -e \".[optuna]\" in the "
            "repository)"
        ) from err
    return optuna


def default_study_name(journal_path: str | Path) -> str:
    """The study name :func:`export_optuna` uses by default: the study directory's name
    (``STUDY`` of ``STUDY/search/journal.sqlite``), else the journal file's stem."""
    layout = StudyLayout.of_journal(journal_path)
    return layout.root.name if layout is not None else Path(journal_path).resolve().stem


def _check_out(out: Path, journal: Path) -> None:
    """``out`` may be created, or is an SQLite file empty or of Optuna: never the journal,
    never another program's file."""
    if out.resolve() == journal.resolve():
        raise ConfigError(f"--out {out} is the search journal itself; choose another file")
    if out.exists() and not out.is_file():
        raise OutputError(f"--out {out} is not a file; choose another path")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputError(f"cannot create the directory of --out {out} ({err}); choose "
                          "another path") from err
    if not out.exists() or out.stat().st_size == 0:
        return
    try:
        conn = sqlite3.connect(f"{out.resolve().as_uri()}?mode=ro", uri=True)
        try:
            tables = {r[0] for r in conn.execute(
                "SELECT name FROM sqlite_master WHERE type = 'table'")}
        finally:
            conn.close()
    except sqlite3.Error as err:
        raise ConfigError(f"--out {out} exists and is not an SQLite file ({err}); remove it or "
                          "choose another file") from err
    if tables and not tables & _OPTUNA_TABLES:
        raise ConfigError(f"--out {out} is an SQLite file of another program (tables "
                          f"{', '.join(sorted(tables)[:5])}), not an Optuna storage; remove it "
                          "or choose another file")


def _bounds(journal: Journal, trials: Sequence[TrialRecord]) -> list[tuple[int, int]]:
    """One ``(low, high)`` per coordinate: the search's box from the journal's configuration
    where it has one, widened to hold every point (a race's incumbent, say), with
    ``low < high``."""
    dim = max((len(t.point) for t in trials), default=0)
    box: list[list[int]] = []
    config = journal.get_meta("search_config")
    try:
        stored = config["optimizer"]["bounds"]
        if len(stored) == dim:
            box = [[int(lo), int(hi)] for lo, hi in stored]
    except (KeyError, TypeError, ValueError):
        pass
    if not box:
        box = [[math.inf, -math.inf] for _ in range(dim)]  # type: ignore[list-item]
    for t in trials:
        for i, v in enumerate(t.point):
            box[i] = [min(box[i][0], int(v)), max(box[i][1], int(v))]
    return [(int(lo), int(hi) if hi > lo else int(lo) + 1) for lo, hi in box]


def _time(stamp: float | None) -> dt.datetime | None:
    return None if stamp is None else dt.datetime.fromtimestamp(stamp)


def _user_attrs(t: TrialRecord) -> dict[str, Any]:
    by_seed = {r.seed: r for r in t.runs}
    return {
        "phase": t.phase,
        "journal_trial": t.id,
        "point": list(t.point),
        "seeds": list(t.seeds),
        # aligned with seeds; None where that seed's run is not done
        "seed_values": [by_seed[s].value if s in by_seed and by_seed[s].status == "done"
                        else None for s in t.seeds],
        "seed_status": [by_seed[s].status if s in by_seed else None for s in t.seeds],
        "stderr": t.stderr,
        "error": t.error,
        "attempts": t.attempts,
        "failures": t.failures,
        "duration_s": t.duration,
    }


def _frozen(optuna, t: TrialRecord, names: Sequence[str], distributions: dict) -> Any:
    state = getattr(optuna.trial.TrialState, STATES[t.status])
    trial = optuna.trial.create_trial(
        params={n: int(v) for n, v in zip(names, t.point)},
        distributions={n: distributions[n] for n, _ in zip(names, t.point)},
        value=float(t.objective) if t.status == "done" and t.objective is not None else None,
        state=state,
        user_attrs=_user_attrs(t),
    )
    # the journal's times, not the export's
    starts = [r.started for r in t.runs if r.started is not None]
    if state != optuna.trial.TrialState.WAITING:
        trial.datetime_start = _time(min(starts) if starts else t.created)
    if state.is_finished():
        ends = [r.finished for r in t.runs if r.finished is not None]
        end = t.finished if t.finished is not None else max(ends, default=None)
        trial.datetime_complete = max(_time(end) or trial.datetime_start,
                                      trial.datetime_start)
    return trial


def export_optuna(journal_path: str | Path, out_path: str | Path, study_name: str | None = None,
                  *, param_prefix: str = "t", study_dir: str | Path | None = None) -> str:
    """Write the trials of a search journal into an Optuna storage, as one new study.

    Each journal trial becomes one Optuna trial, in id order: parameters ``t1``, ``t2``, ...
    (``param_prefix`` and the coordinate, 1-based), each an ``IntDistribution`` over the
    search's box (the journal's stored bounds, widened to every point; else the points' range,
    widened so that low < high); value: the
    trial's objective (the mean over its seeds) when done; state: ``COMPLETE`` (done),
    ``FAIL`` (failed), ``RUNNING`` (running) or ``WAITING`` (pending); user attributes:
    ``phase``, ``journal_trial`` (the journal's id), ``point``, ``seeds``, ``seed_values`` and
    ``seed_status`` (aligned with ``seeds``; ``None`` for a run not done), ``stderr``,
    ``error``, ``attempts``, ``failures`` and ``duration_s``. The study maximises and holds the
    user attributes ``study_dir``, ``journal``, ``bocurriculum_version`` and ``bounds``.

    Args:
        journal_path: the journal (``STUDY/search/journal.sqlite``); only read.
        out_path: the Optuna storage file, opened as ``sqlite:///out_path``; created if
            missing, or an Optuna file that holds no study of this name.
        study_name: the Optuna study's name (default: :func:`default_study_name`).
        param_prefix: the start of the parameters' names (``"t"``: ``t1``, ``t2``, ...).
        study_dir: the study directory, for the study's user attributes (default: the
            journal's grandparent when the journal is ``search/journal.sqlite``).

    Returns:
        The Optuna study's name.

    Raises:
        MissingExtraError: if Optuna is not installed.
        ConfigError: if the journal does not exist, ``out_path`` already holds a study of this
            name, or is the journal or another program's SQLite file.
        ResumeError: if the journal cannot be read.
    """
    journal_path, out = Path(journal_path), Path(out_path)
    if not journal_path.is_file():
        raise ConfigError(f"no search journal at {journal_path}; run the study's search first "
                          "(bocurriculum run or bocurriculum search)")
    optuna = _optuna()
    name = study_name or default_study_name(journal_path)
    _check_out(out, journal_path)
    with Journal(journal_path, read_only=True) as journal:
        trials = journal.trials()
        bounds = _bounds(journal, trials)
    names = [f"{param_prefix}{i + 1}" for i in range(len(bounds))]
    distributions = {n: optuna.distributions.IntDistribution(lo, hi)
                     for n, (lo, hi) in zip(names, bounds)}
    frozen = [_frozen(optuna, t, names, distributions) for t in trials]
    if study_dir is None and (layout := StudyLayout.of_journal(journal_path)) is not None:
        study_dir = layout.root
    storage = f"sqlite:///{out}"
    verbosity = optuna.logging.get_verbosity()
    optuna.logging.set_verbosity(optuna.logging.WARNING)  # no "A new study created" line
    try:
        try:
            study = optuna.create_study(storage=storage, study_name=name,
                                        direction="maximize", load_if_exists=False)
        except optuna.exceptions.DuplicatedStudyError as err:
            raise ConfigError(f"{out} already holds an Optuna study named {name!r}; pass "
                              "another --study-name or remove the file") from err
        try:
            attrs = {"study_dir": None if study_dir is None else str(Path(study_dir).resolve()),
                     "journal": str(journal_path.resolve()),
                     "bocurriculum_version": _version(),
                     "bounds": {n: list(b) for n, b in zip(names, bounds)}}
            for key, value in attrs.items():
                study.set_user_attr(key, value)
            study.add_trials(frozen)
        except BaseException:
            optuna.delete_study(study_name=name, storage=storage)  # never half a study
            raise
    finally:
        optuna.logging.set_verbosity(verbosity)
    return name


def _version() -> str:
    from bocurriculum import __version__

    return __version__
