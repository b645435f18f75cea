import json
import signal
import sqlite3
import subprocess
import sys
import time

import numpy as np
import pytest

from bocurriculum.search import Journal, JournalConfigError, TrialRecord


def test_trial_lifecycle_is_recorded(tmp_path):
    with Journal(tmp_path / "run" / "journal.sqlite") as j:
        tid = j.add_trial("warmup", [160, 342, 740])
        rec = j.get(tid)
        assert (rec.status, rec.attempts, rec.point, rec.phase) == ("pending", 0, (160, 342, 740),
                                                                    "warmup")
        assert j.mark_running(tid) == 1
        assert j.record_failure(tid, "boom", max_retries=1) is True
        assert j.get(tid).status == "pending" and j.get(tid).error == "boom"
        assert j.mark_running(tid) == 2
        j.mark_done(tid, 12.5, {"curve": np.arange(3), "best": np.float32(2.0)},
                    {"model": "trial-1/model.zip"})
        rec = j.get(tid)
    assert isinstance(rec, TrialRecord)
    assert (rec.status, rec.objective, rec.attempts, rec.failures) == ("done", 12.5, 2, 1)
    assert rec.metrics == {"curve": [0, 1, 2], "best": 2.0}
    assert rec.artefacts == {"model": "trial-1/model.zip"}
    assert rec.error == "boom" and rec.duration >= 0 and rec.finished >= rec.started
    json.dumps(rec.to_dict())


def test_failures_beyond_max_retries_fail_the_trial(tmp_path):
    with Journal(tmp_path / "j.sqlite") as j:
        tid = j.add_trial("bo", [1, 2])
        for _ in range(2):
            j.mark_running(tid)
            assert j.record_failure(tid, "worker died", max_retries=1) is (j.get(tid).failures <= 1)
        assert j.get(tid).status == "failed"
        assert [t.id for t in j.trials(status="failed")] == [tid] and j.completed() == []


def test_reopening_keeps_everything_and_requeues_running(tmp_path):
    path = tmp_path / "j.sqlite"
    with Journal(path) as j:
        a, b, c = (j.add_trial("warmup", [i, i + 1]) for i in range(3))
        j.mark_running(a)
        j.mark_done(a, 1.0)
        j.mark_running(b)
    with Journal(path) as j:
        assert j.requeue_running() == [b]
        rec = j.get(b)
        assert rec.status == "pending" and rec.attempts == 1 and rec.failures == 0
        assert "interrupted" in rec.error
        assert [t.id for t in j.completed()] == [a]
        assert [t.id for t in j.trials(status="pending")] == [b, c]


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
        tid = j.add_trial("bo", [1, 2])
        with pytest.raises(ValueError, match="must be running for this change; it is pending"):
            j.mark_done(tid, 1.0)
        j.mark_running(tid)
        with pytest.raises(ValueError, match="objective must be a finite number; got nan"):
            j.mark_done(tid, float("nan"))
        with pytest.raises(KeyError, match="no trial with id 99"):
            j.get(99)


WRITER = """
import sys, itertools
from bocurriculum.search import Journal
j = Journal(sys.argv[1])
print("ready", flush=True)
for i in itertools.count():
    t = j.add_trial("bo", [i, i + 1])
    j.mark_running(t)
    j.mark_done(t, float(i), {"curve": list(range(50))})
    j.set_meta("last", i)
"""


def test_kill_9_mid_write_never_corrupts(tmp_path):
    path = tmp_path / "j.sqlite"
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(path)], stdout=subprocess.PIPE,
                            text=True)
    assert proc.stdout.readline().strip() == "ready"
    time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait(10)
    with sqlite3.connect(path) as conn:
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    with Journal(path) as j:
        trials = j.trials()
        assert trials, "the writer should have committed some trials"
        # every committed write is whole: at most the last trial is mid-way
        assert all(t.status == "done" and t.objective == t.id - 1 for t in trials[:-1])
        assert trials[-1].status in ("pending", "running", "done")
        assert j.get_meta("last") in (len(trials) - 1, len(trials) - 2, None)
