import json
import math
import signal
import sqlite3
import subprocess
import sys
import time

import numpy as np
import pytest

from bocurriculum.errors import ResumeError
from bocurriculum.search import Journal, JournalConfigError, RunRecord, TrialRecord


def test_trial_and_run_lifecycle_is_recorded(tmp_path):
    with Journal(tmp_path / "run" / "journal.sqlite") as j:
        tid = j.add_trial("warmup", [160, 342, 740], seeds=[0, 1])
        rec = j.get(tid)
        assert (rec.status, rec.attempts, rec.point, rec.phase, rec.seeds) == (
            "pending", 0, (160, 342, 740), "warmup", (0, 1))
        assert [(r.seed, r.status) for r in rec.runs] == [(0, "pending"), (1, "pending")]
        assert j.mark_running(tid, 0) == 1
        assert j.get(tid).status == "running"
        assert j.record_failure(tid, 0, "boom", max_retries=1) is True
        assert j.run(tid, 0).status == "pending" and j.run(tid, 0).error == "boom"
        assert j.get(tid).status == "running" and j.get(tid).error == "boom"
        assert j.mark_running(tid, 0) == 2
        assert j.mark_done(tid, 0, 10.0, {"curve": np.arange(3), "best": np.float32(2.0)},
                           {"model": "trial-1/seed-0/model.zip"}) is False
        mid = j.get(tid)
        assert mid.status == "running" and mid.objective is None and mid.values == (10.0,)
        assert j.mark_running(tid, 1) == 1
        assert j.mark_done(tid, 1, 14.0, {"curve": [5]}) is True
        rec = j.get(tid)
    assert isinstance(rec, TrialRecord) and all(isinstance(r, RunRecord) for r in rec.runs)
    assert (rec.status, rec.values, rec.attempts, rec.failures) == ("done", (10.0, 14.0), 3, 1)
    assert rec.objective == 12.0
    assert rec.stderr == pytest.approx(2.0)  # sd sqrt(8) over sqrt(2) seeds
    assert rec.metrics == {"curve": [0, 1, 2], "best": 2.0}  # of the first seed
    assert rec.runs[1].metrics == {"curve": [5]}
    assert rec.artefacts == {"model": "trial-1/seed-0/model.zip"}
    first = rec.runs[0]
    assert (first.attempts, first.failures, first.error) == (2, 1, "boom")
    assert first.duration >= 0 and first.finished >= first.started
    assert rec.duration == pytest.approx(sum(r.duration for r in rec.runs))
    assert rec.finished >= rec.created
    json.dumps(rec.to_dict())


def test_one_seed_has_zero_stderr(tmp_path):
    with Journal(tmp_path / "j.sqlite") as j:
        tid = j.add_trial("bo", [1, 2])
        j.mark_running(tid, 0)
        assert j.mark_done(tid, 0, 3.5) is True
        assert (j.get(tid).objective, j.get(tid).stderr, j.get(tid).seeds) == (3.5, 0.0, (0,))


def test_a_run_failing_beyond_max_retries_fails_its_trial(tmp_path):
    with Journal(tmp_path / "j.sqlite") as j:
        tid = j.add_trial("bo", [1, 2], seeds=[3, 4])
        j.mark_running(tid, 3)
        j.mark_done(tid, 3, 1.0)
        for n in range(2):
            j.mark_running(tid, 4)
            assert j.record_failure(tid, 4, "worker died", max_retries=1) is (n == 0)
        rec = j.get(tid)
        assert rec.status == "failed" and rec.error == "seed 4: worker died"
        assert [r.status for r in rec.runs] == ["done", "failed"]
        assert (rec.attempts, rec.failures) == (3, 2)
        assert [t.id for t in j.trials(status="failed")] == [tid] and j.completed() == []


def test_a_sibling_finishing_after_the_trial_failed_does_not_revive_it(tmp_path):
    with Journal(tmp_path / "j.sqlite") as j:
        tid = j.add_trial("bo", [1, 2], seeds=[0, 1])
        j.mark_running(tid, 0)
        j.mark_running(tid, 1)
        assert j.record_failure(tid, 1, "oom", max_retries=0) is False
        assert j.mark_done(tid, 0, 5.0) is False
        assert j.get(tid).status == "failed" and j.get(tid).objective is None


def test_mark_failed_fails_the_unfinished_runs_too(tmp_path):
    with Journal(tmp_path / "j.sqlite") as j:
        tid = j.add_trial("confirm", [1, 2], seeds=[0, 1, 2])
        j.mark_running(tid, 0)
        j.mark_done(tid, 0, 1.0)
        j.mark_running(tid, 1)
        j.mark_failed(tid, "given up")
        rec = j.get(tid)
        assert (rec.status, rec.error) == ("failed", "given up")
        assert [r.status for r in rec.runs] == ["done", "failed", "failed"]
        assert j.runs(status="pending") == [] and len(j.runs(status="failed")) == 2


def test_reopening_keeps_everything_and_requeues_running_runs(tmp_path):
    path = tmp_path / "j.sqlite"
    with Journal(path) as j:
        a, b, c = (j.add_trial("warmup", [i, i + 1], seeds=[0, 1]) for i in range(3))
        for seed in (0, 1):
            j.mark_running(a, seed)
            j.mark_done(a, seed, 1.0 + seed)
        j.mark_running(b, 0)
        j.mark_done(b, 0, 2.0)
        j.mark_running(b, 1)
        j.mark_running(c, 1)
    with Journal(path) as j:
        assert j.requeue_running() == [(b, 1), (c, 1)]
        assert j.requeue_running() == []
        run = j.run(b, 1)
        assert run.status == "pending" and run.attempts == 1 and run.failures == 0
        assert "interrupted" in run.error
        assert j.run(b, 0).status == "done"  # the finished sibling is kept
        assert [t.id for t in j.completed()] == [a] and j.get(a).objective == 1.5
        # a trial with a started run stays running until all its runs are done
        assert [t.status for t in j.trials()] == ["done", "running", "running"]
        assert [(r.trial, r.seed) for r in j.runs(status="pending")] == [(b, 1), (c, 0), (c, 1)]


def test_queries_filter_by_status_and_phase(tmp_path):
    with Journal(tmp_path / "j.sqlite") as j:
        w = j.add_trial("warmup", [1, 2])
        b = j.add_trial("bo", [2, 3])
        c = j.add_trial("confirm", [1, 2], seeds=[7, 8])
        for t in (w, b):
            j.mark_running(t, 0)
            j.mark_done(t, 0, float(t))
        assert [t.id for t in j.trials(phase="bo")] == [b]
        assert [t.id for t in j.completed(phase="warmup")] == [w]
        assert [t.id for t in j.trials(status="pending", phase="confirm")] == [c]
        assert [(r.trial, r.seed) for r in j.runs()] == [(w, 0), (b, 0), (c, 7), (c, 8)]
        with pytest.raises(ValueError, match="status must be one of"):
            j.trials(status="finished")
        with pytest.raises(ValueError, match="phase must be one of"):
            j.trials(phase="search")
        with pytest.raises(ValueError, match="status must be one of"):
            j.runs(status="finished")


def test_a_different_config_is_refused(tmp_path):
    path = tmp_path / "j.sqlite"
    with Journal(path) as j:
        j.ensure_config({"optimizer": {"seed": 0, "ucb_lambda": 1.9}, "warmup": [[1, 2]]})
        j.ensure_config({"warmup": [[1, 2]], "optimizer": {"ucb_lambda": 1.9, "seed": 0}})
    with Journal(path) as j, pytest.raises(JournalConfigError, match=(
            r"different configuration.*optimizer: journal has \{'seed': 0, 'ucb_lambda': 1.9\}, "
            r"this run has \{'seed': 1, 'ucb_lambda': 1.9\}.*new output directory")):
        j.ensure_config({"optimizer": {"seed": 1, "ucb_lambda": 1.9}, "warmup": [[1, 2]]})


def test_invalid_writes_are_rejected(tmp_path):
    with Journal(tmp_path / "j.sqlite") as j:
        with pytest.raises(ValueError, match="phase must be one of"):
            j.add_trial("train", [1, 2])
        with pytest.raises(ValueError, match="point must hold integers"):
            j.add_trial("bo", [1.5, 2])
        for seeds in ([], [0, 0], [0.5], [True]):
            with pytest.raises(ValueError, match="seeds must be distinct integers"):
                j.add_trial("bo", [1, 2], seeds=seeds)
        assert j.trials() == []
        tid = j.add_trial("bo", [1, 2], seeds=[0, 1])
        with pytest.raises(ValueError, match="must be running for this change; it is pending"):
            j.mark_done(tid, 0, 1.0)
        with pytest.raises(ValueError, match="must be running for this change; it is pending"):
            j.record_failure(tid, 0, "x", max_retries=1)
        j.mark_running(tid, 0)
        with pytest.raises(ValueError, match="must be pending for this change; it is running"):
            j.mark_running(tid, 0)
        for bad in (float("nan"), float("inf"), True, "1.0"):
            with pytest.raises(ValueError, match="value must be a finite number"):
                j.mark_done(tid, 0, bad)
        assert j.run(tid, 0).status == "running"
        with pytest.raises(KeyError, match="no trial with id 99"):
            j.get(99)
        with pytest.raises(KeyError, match="no run of trial 1 with seed 5"):
            j.run(tid, 5)
        with pytest.raises(KeyError, match="no run of trial 1 with seed 5"):
            j.mark_running(tid, 5)


def test_a_schema_1_journal_is_refused(tmp_path):
    path = tmp_path / "old.sqlite"
    with sqlite3.connect(path) as conn:  # the old layout: one seed per trial, no runs table
        conn.execute("CREATE TABLE trials (id INTEGER PRIMARY KEY, phase TEXT, point TEXT, "
                     "status TEXT, objective REAL, attempts INTEGER, failures INTEGER)")
        conn.execute("INSERT INTO trials VALUES (1, 'warmup', '[1, 2]', 'done', 1.0, 1, 0)")
    with pytest.raises(ResumeError, match="older bocurriculum.*schema 1.*new output directory"):
        Journal(path)
    with sqlite3.connect(path) as conn:  # left as it was
        assert conn.execute("SELECT COUNT(*) FROM trials").fetchone()[0] == 1
        assert conn.execute("SELECT name FROM sqlite_master WHERE name = 'runs'").fetchone() \
            is None


# The trials table of journal schema 2 (before the random-search phases), as it was written.
_SCHEMA_2_TRIALS = """CREATE TABLE trials (
    id        INTEGER PRIMARY KEY AUTOINCREMENT,
    phase     TEXT NOT NULL CHECK (phase IN ('warmup', 'bo', 'confirm')),
    point     TEXT NOT NULL,
    seeds     TEXT NOT NULL,
    status    TEXT NOT NULL CHECK (status IN ('pending', 'running', 'done', 'failed')),
    objective REAL,
    stderr    REAL,
    created   REAL NOT NULL,
    finished  REAL,
    error     TEXT
)"""


def test_a_schema_2_journal_is_migrated_in_place_keeping_its_trials(tmp_path):
    path = tmp_path / "j.sqlite"
    with Journal(path) as j:  # a journal with a done trial, then its table made schema 2
        tid = j.add_trial("warmup", [3, 5], seeds=[0, 1])
        for seed, value in ((0, 1.0), (1, 3.0)):
            j.mark_running(tid, seed)
            j.mark_done(tid, seed, value)
        j.add_trial("confirm", [3, 5], seeds=[2])
    conn = sqlite3.connect(path, isolation_level=None)
    conn.execute("CREATE TABLE old AS SELECT * FROM trials")
    conn.execute("DROP TABLE trials")
    conn.execute(_SCHEMA_2_TRIALS)
    conn.execute("INSERT INTO trials SELECT * FROM old")
    conn.execute("DROP TABLE old")
    conn.execute("UPDATE meta SET value = '2' WHERE key = 'schema'")
    with pytest.raises(sqlite3.IntegrityError):  # schema 2 refuses the new phase
        conn.execute("INSERT INTO trials (phase, point, seeds, status, created) "
                     "VALUES ('random', '[1, 2]', '[0]', 'pending', 0)")
    conn.close()
    with Journal(path) as j:
        trials = j.trials()
        assert [(t.phase, list(t.point), t.status) for t in trials] == [
            ("warmup", [3, 5], "done"), ("confirm", [3, 5], "pending")]
        assert trials[0].objective == 2.0 and trials[0].values == (1.0, 3.0)
        assert str(j.get_meta("schema")) == "4"  # to the races' phases as well
        assert j.get(j.add_trial("race", [3, 5], seeds=[4, 5])).phase == "race"
        rid = j.add_trial("random", [4, 6], seeds=[0, 1])
        assert j.get(rid).phase == "random" and rid == 4
        j.mark_running(rid, 0)
        j.mark_done(rid, 0, 5.0)
        assert j.run(rid, 0).value == 5.0
    with Journal(path) as j:  # a migrated journal opens as it is
        assert [t.phase for t in j.trials()] == ["warmup", "confirm", "race", "random"]


def test_a_file_that_is_not_sqlite_is_refused(tmp_path):
    path = tmp_path / "journal.sqlite"
    path.write_text("not a database, just some text " * 100)
    with pytest.raises(ResumeError, match="not a readable search journal"):
        Journal(path)


WRITER = """
import sys, itertools
from bocurriculum.search import Journal
j = Journal(sys.argv[1])
print("ready", flush=True)
for i in itertools.count():
    t = j.add_trial("bo", [i, i + 1], seeds=[0, 1])
    for seed in (0, 1):
        j.mark_running(t, seed)
        j.mark_done(t, seed, float(i + seed), {"curve": list(range(50))})
    j.set_meta("last", i)
"""


def test_kill_9_mid_write_never_corrupts(tmp_path):
    path = tmp_path / "j.sqlite"
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(path)], stdout=subprocess.PIPE,
                            text=True)
    assert proc.stdout.readline().strip() == "ready"
    time.sleep(0.3)
    proc.send_signal(signal.SIGKILL)
    proc.wait(10)
    with sqlite3.connect(path) as conn:
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    with Journal(path) as j:
        trials = j.trials()
        assert len(trials) >= 2, "the writer should have committed some trials"
        # every committed write is whole: at most the last trial is mid-way, and every trial
        # has both its runs (they are added in the same transaction)
        for t in trials[:-1]:
            assert t.status == "done" and t.values == (t.id - 1.0, float(t.id))
            assert t.objective == t.id - 0.5 and math.isclose(t.stderr, 0.5)
        assert trials[-1].status in ("pending", "running", "done")
        assert all(len(t.runs) == 2 for t in trials)
        assert j.get_meta("last") in (len(trials) - 1, len(trials) - 2)
