"""Helpers of ``test_determinism.py``: a small study config whose scores differ between seeds
and curricula, the CLI as a subprocess, kill -9 at moments chosen from what the study
directory shows, and snapshots of a study's results with the timings left out.

Everything here reads the study directory only (the journal, best.json, eval/summary.json,
report.md): the tests compare what a user would compare.
"""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

# The smoke preset, made just big enough that the scores depend on the training seed and the
# curriculum (at the smoke preset's own settings every run scores the same value, so a
# determinism check could not fail): a larger learning rate, 16 episodes, 3 scoring episodes.
OVERRIDES = {
    "ppo": {"learning_rate": 3e-3, "curriculum_learning_rate": 3e-3},
    "train": {"episodes": 16},
    # one seed per trial after a 2-seed first trial: fewer runs to repeat in every study
    # here (the answer is compared, not the signal test, which needs 2 seeds per trial)
    "search": {"final_eval_episodes": 3, "seeds": 1, "noise_seeds": 2},
    "eval": {"test_episodes": 6},
}
PRESET = "smoke"


def write_toml(path: Path, data: dict = OVERRIDES) -> Path:
    """``data`` (one level of tables of numbers) as a TOML file for ``--config``."""
    lines = []
    for section, values in data.items():
        lines.append(f"[{section}]")
        lines += [f"{k} = {json.dumps(v)}" for k, v in values.items()]
        lines.append("")
    path.write_text("\n".join(lines))
    return path


def cli_command(out: Path, config: Path, parallel: int, executor: str = "local") -> list[str]:
    """``bocurriculum run`` of the smoke preset with ``config`` into ``out``."""
    return [sys.executable, "-m", "bocurriculum.cli", "run", "--preset", PRESET, "--quiet",
            "--out", str(out), "--config", str(config), "--parallel", str(parallel),
            "--executor", executor]


def subprocess_env() -> dict[str, str]:
    env = dict(os.environ)
    env.update({"SDL_VIDEODRIVER": "dummy", "MPLBACKEND": "Agg", "PYTHONUNBUFFERED": "1",
                "RAY_USAGE_STATS_ENABLED": "0"})
    return env


def start(cmd: Sequence[str], log: Path) -> subprocess.Popen:
    f = log.open("ab")
    try:
        return subprocess.Popen(list(cmd), stdout=f, stderr=subprocess.STDOUT,
                                env=subprocess_env())
    finally:
        f.close()


# ----------------------------------------------------------------------------- processes
def _ppids() -> dict[int, int]:
    out = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        # pid (comm) state ppid ...: comm may hold spaces and parentheses
        out[int(entry)] = int(stat.rsplit(")", 1)[1].split()[1])
    return out


def descendants(pid: int) -> set[int]:
    """Every live process below ``pid``."""
    ppids = _ppids()
    found, frontier = set(), {pid}
    while frontier:
        frontier = {p for p, pp in ppids.items() if pp in frontier} - found
        found |= frontier
    return found


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def kill9(proc: subprocess.Popen, grace_s: float = 15.0) -> list[int]:
    """SIGKILL the study process (only it, as ``kill -9 PID`` would), then wait until the
    processes it had started are gone too (its workers exit when they see their driver die).
    Returns the ones still alive after ``grace_s`` (killed then, so no orphan writes on)."""
    kids = descendants(proc.pid)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    deadline = time.time() + grace_s
    while time.time() < deadline and any(_alive(p) for p in kids):
        time.sleep(0.05)
    left = [p for p in kids if _alive(p)]
    for p in left:
        try:
            os.kill(p, signal.SIGKILL)
        except ProcessLookupError:
            pass
    return left


# ----------------------------------------------------------------------------- progress
def journal_rows(out: Path, sql: str) -> list[tuple]:
    path = out / "search" / "journal.sqlite"
    if not path.exists():
        return []
    try:
        conn = sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=1.0)
        try:
            return conn.execute(sql).fetchall()
        finally:
            conn.close()
    except sqlite3.Error:
        return []


def checkpointed_unfinished(run_dirs: Sequence[Path]) -> list[Path]:
    """Run directories that hold a training checkpoint but no finished summary."""
    return [d for d in run_dirs
            if (d / "checkpoint" / "state.json").exists() and not (d / "summary.json").exists()]


def baseline_dirs(out: Path) -> list[Path]:
    return [d for scheme in ("default", "manual", "bo")
            for d in sorted((out / "runs" / scheme).glob("seed_*"))]


def running_search_dirs(out: Path) -> list[Path]:
    rows = journal_rows(out, "SELECT trial, seed FROM runs WHERE status = 'running'")
    return [out / "search" / "trials" / f"trial_{t:03d}" / f"seed_{s:02d}" for t, s in rows]


@dataclass(frozen=True)
class Kill:
    """A kill moment: ``ready(out)`` says from the study directory that it has come."""

    name: str
    ready: Callable[[Path], bool]
    parallel: int  # the --parallel of the segment that this kill ends


def run_with_kills(out: Path, config: Path, kills: Sequence[Kill], final_parallel: int,
                   log: Path, timeout_s: float = 600.0) -> list[dict]:
    """Runs the study as ``bocurriculum run`` subprocesses: each segment runs until its kill
    moment has come and is then SIGKILLed; the next segment resumes; the last one runs to the
    end. Returns, per kill, what the study directory showed right after it."""
    seen = []
    deadline = time.time() + timeout_s
    for kill in kills:
        proc = start(cli_command(out, config, kill.parallel), log)
        try:
            while not kill.ready(out):
                rc = proc.poll()
                if rc is not None:
                    raise AssertionError(
                        f"the study ended (rc {rc}) before the kill moment {kill.name!r} came; "
                        f"see {log}")
                if time.time() > deadline:
                    raise AssertionError(f"timed out waiting for the kill moment {kill.name!r}")
                time.sleep(0.05)
        except BaseException:
            kill9(proc)
            raise
        orphans = kill9(proc)
        seen.append({"name": kill.name, "orphans": orphans, **progress(out)})
    proc = start(cli_command(out, config, final_parallel), log)
    try:
        rc = proc.wait(max(deadline - time.time(), 1.0))
    except subprocess.TimeoutExpired:
        kill9(proc)
        raise
    assert rc == 0, f"the resumed study failed (rc {rc}); see {log}:\n{log.read_text()[-3000:]}"
    return seen


def progress(out: Path) -> dict:
    """What has been finished, as the study directory shows it."""
    summary = out / "eval" / "summary.json"
    try:
        jobs = sum(len(labels) for seeds in json.loads(summary.read_text()).values()
                   for labels in seeds.values())
    except (OSError, ValueError):
        jobs = 0
    return {
        "baselines_done": sum((d / "summary.json").exists() for d in baseline_dirs(out)),
        "resumable_checkpoints": [str(p) for p in
                                  checkpointed_unfinished(baseline_dirs(out)
                                                          + running_search_dirs(out))],
        "runs_done": len(journal_rows(out, "SELECT 1 FROM runs WHERE status = 'done'")),
        "best": (out / "search" / "best.json").exists(),
        "eval_jobs": jobs,
        "report": (out / "report.md").exists(),
    }


# ----------------------------------------------------------------------------- snapshots
_TIMING_WORDS = ("second", "wall", "duration", "elapsed", "timing", "started", "finished")


def drop_timings(obj):
    """``obj`` without any mapping key that names a time."""
    if isinstance(obj, dict):
        return {k: drop_timings(v) for k, v in obj.items()
                if not any(w in str(k).lower() for w in _TIMING_WORDS)}
    if isinstance(obj, list):
        return [drop_timings(v) for v in obj]
    return obj


def canonical(obj) -> str:
    """JSON text (NaN stays NaN, so equal NaNs compare equal as text)."""
    return json.dumps(obj, sort_keys=True, allow_nan=True)


def journal_snapshot(out: Path) -> dict:
    """The journal's results: trials (id, phase, point, seeds, status, objective, stderr)
    and runs (trial, seed, status, value)."""
    from bocurriculum.search.journal import Journal

    with Journal(out / "search" / "journal.sqlite") as journal:
        trials = [(t.id, t.phase, list(t.point), list(t.seeds), t.status, t.objective, t.stderr)
                  for t in journal.trials()]
        runs = [(r.trial, r.seed, r.status, r.value) for r in journal.runs()]
    return {"trials": trials, "runs": runs}


TIMING_COLUMNS = ("Wall time (s)", "Run time (s)", "Seconds", "h:mm:ss")


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def normalize_report(text: str, drop_columns: Sequence[str] = ()) -> str:
    """``report.md`` without what depends on timing: the wall-clock table, the shared
    prefixes' saving, and the columns named in ``TIMING_COLUMNS`` and ``drop_columns`` of
    every table."""
    out: list[str] = []
    drop = set(TIMING_COLUMNS) | set(drop_columns)
    keep: list[int] | None = None  # column indices kept in the current table
    skip_table = False
    for line in text.splitlines():
        if line.startswith("Wall-clock time per step"):
            skip_table = True
            continue
        if line.startswith("- shared training prefixes:"):  # compute, not numbers: which
            continue  # runs found a prefix to fork from depends on the order they ran in
        if not line.startswith("|"):
            keep = None
            if line.strip():
                skip_table = False
            out.append(line)
            continue
        if skip_table:
            continue
        cells = _cells(line)
        if keep is None:  # the header row of a table
            keep = [i for i, c in enumerate(cells) if c not in drop]
        out.append("| " + " | ".join(cells[i] for i in keep if i < len(cells)) + " |")
    return "\n".join(out)


def study_snapshot(out: Path, drop_columns: Sequence[str] = ()) -> dict:
    """Everything the determinism tests compare, as plain data."""
    best = json.loads((out / "search" / "best.json").read_text())
    summary = json.loads((out / "eval" / "summary.json").read_text())
    return {
        "journal": journal_snapshot(out),
        "best": canonical(drop_timings(best)),
        "summary": canonical(drop_timings(summary)),
        "report": normalize_report((out / "report.md").read_text(), drop_columns),
    }
