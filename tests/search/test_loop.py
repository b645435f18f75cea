import signal
import sqlite3
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest
from search_tasks import (
    BOTH_BOUNDS,
    BOTH_LENGTH_SCALES,
    CountingObjective,
    FlakyObjective,
    InlineExecutor,
    InterruptAt,
    KillOnceObjective,
    bump,
    bump_objective,
)

from bocurriculum.executors import make_executor
from bocurriculum.search import (
    CurriculumBO,
    Journal,
    JournalConfigError,
    run_search,
    warmup_points,
)

WARMUP = warmup_points(BOTH_BOUNDS, 5)


def fresh(**kwargs):
    return CurriculumBO(BOTH_BOUNDS, BOTH_LENGTH_SCALES, **{"n_restarts": 10, **kwargs})


def executions(root):
    """Trial id -> number of finished executions, from CountingObjective's files."""
    return Counter(int(p.name.split("-")[1]) for p in Path(root).glob("finish-*"))


def test_warmup_then_bo_finds_the_bump(tmp_path, capsys):
    with Journal(tmp_path / "j.sqlite") as journal:
        result = run_search(bump_objective, fresh(), journal, InlineExecutor(1), WARMUP, 14,
                            progress=True)
    assert [t.phase for t in result.trials] == ["warmup"] * 5 + ["bo"] * 14
    assert [list(t.point) for t in result.trials[:5]] == WARMUP
    assert result.n_done == 19 and result.n_failed == 0
    assert result.best.objective == max(t.objective for t in result.trials) >= 97.0
    assert result.best.metrics == {"curve": [1.0, 2.0], "trial": result.best.id}
    assert len({t.point for t in result.trials}) == 19
    assert "search" in capsys.readouterr().err  # the progress bar


def test_parallel_trials_keep_k_in_flight_and_pass_them_as_pending(tmp_path, monkeypatch):
    optimizer = fresh()
    pending_sizes = []
    ask = optimizer.ask

    def spy(n=1, pending=None, exclude=None):
        pending_sizes.append(len(pending or []))
        return ask(n, pending=pending, exclude=exclude)

    monkeypatch.setattr(optimizer, "ask", spy)
    executor = InlineExecutor(2)
    with Journal(tmp_path / "j.sqlite") as journal:
        result = run_search(bump_objective, optimizer, journal, executor, WARMUP[:3], 6,
                            progress=False)
    assert executor.max_in_flight == 2
    assert pending_sizes and all(size == 1 for size in pending_sizes)
    assert result.n_done == 9 and len({t.point for t in result.trials}) == 9


def test_failed_trials_are_retried_then_given_up_and_the_search_goes_on(tmp_path):
    with Journal(tmp_path / "j.sqlite") as journal:
        result = run_search(FlakyObjective(fail_trials=(2, 4), n_fail=1), fresh(), journal,
                            InlineExecutor(1), WARMUP[:3], 3, max_retries=1, progress=False)
        assert journal.get(2).attempts == 2 and journal.get(2).status == "done"
    with Journal(tmp_path / "k.sqlite") as journal:
        result = run_search(FlakyObjective(fail_trials=(2,), n_fail=99), fresh(), journal,
                            InlineExecutor(1), WARMUP[:3], 3, max_retries=2, progress=False)
    failed = [t for t in result.trials if t.status == "failed"]
    assert [(t.id, t.attempts, t.failures) for t in failed] == [(2, 3, 3)]
    assert "flaky failure of trial 2 attempt 3" in failed[0].error
    assert result.n_done == 5 and len(result.trials) == 6
    assert failed[0].point not in {t.point for t in result.trials if t.status == "done"}


@pytest.mark.parametrize(("returned", "message"), [
    ({"objective": float("nan")}, "must be a finite number; got nan"),
    ({"score": 1.0}, "dict with an 'objective' key"),
    (3.0, "dict with an 'objective' key"),
])
def test_invalid_results_count_as_failed_attempts(tmp_path, returned, message):
    with Journal(tmp_path / "j.sqlite") as journal:
        result = run_search(lambda *a: returned, fresh(), journal, InlineExecutor(1), WARMUP[:1],
                            0, max_retries=1, progress=False)
    (trial,) = result.trials
    assert trial.status == "failed" and trial.attempts == 2 and message in trial.error
    assert result.best is None


def test_resume_redoes_the_interrupted_trial_and_no_done_one(tmp_path):
    path, root = tmp_path / "j.sqlite", tmp_path
    counting = CountingObjective(str(root))
    with Journal(path) as journal, pytest.raises(KeyboardInterrupt):
        run_search(InterruptAt(7, counting), fresh(), journal, InlineExecutor(1), WARMUP, 4,
                   progress=False)
    with Journal(path) as journal:
        assert journal.get(7).status == "running"
        assert [t.id for t in journal.completed()] == list(range(1, 7))
    with Journal(path) as journal:
        result = run_search(counting, fresh(), journal, InlineExecutor(1), WARMUP, 4,
                            progress=False)
    assert executions(root) == Counter(range(1, 10))  # each trial ran to the end exactly once
    assert result.n_done == 9 and journal_attempts(path)[7] == 2
    # a finished search rerun does nothing and picks the same best
    with Journal(path) as journal:
        again = run_search(counting, fresh(), journal, InlineExecutor(1), WARMUP, 4,
                           progress=False)
    assert executions(root) == Counter(range(1, 10)) and again.best == result.best


def journal_attempts(path):
    with Journal(path) as journal:
        return {t.id: t.attempts for t in journal.trials()}


def test_resume_with_another_config_is_refused(tmp_path):
    path = tmp_path / "j.sqlite"
    with Journal(path) as journal:
        run_search(bump_objective, fresh(), journal, InlineExecutor(1), WARMUP[:2], 1,
                   progress=False, config={"preset": "quick"})
    with Journal(path) as journal, pytest.raises(JournalConfigError, match="ucb_lambda"):
        run_search(bump_objective, fresh(ucb_lambda=3.1), journal, InlineExecutor(1),
                   WARMUP[:2], 1, progress=False, config={"preset": "quick"})
    with Journal(path) as journal, pytest.raises(JournalConfigError, match="preset"):
        run_search(bump_objective, fresh(), journal, InlineExecutor(1), WARMUP[:2], 1,
                   progress=False, config={"preset": "paper"})


def test_reevaluation_picks_among_the_top_k_and_is_kept(tmp_path):
    calls = []

    def reevaluate(trial):
        calls.append(trial.id)
        return -trial.objective  # the worst of the top 3 wins

    path = tmp_path / "j.sqlite"
    for _ in range(2):
        with Journal(path) as journal:
            result = run_search(bump_objective, fresh(), journal, InlineExecutor(1), WARMUP, 2,
                                progress=False, reevaluate=reevaluate, top_k=3)
    top3 = sorted((t for t in result.trials), key=lambda t: -t.objective)[:3]
    assert result.best == top3[-1]
    assert set(result.reevaluated) == {t.id for t in top3}
    assert sorted(calls) == sorted(t.id for t in top3)  # not again on the second run


def test_invalid_arguments_are_rejected(tmp_path):
    with Journal(tmp_path / "j.sqlite") as journal:
        def run(**kw):
            args = {"objective": bump_objective, "optimizer": fresh(), "journal": journal,
                    "executor": InlineExecutor(1), "warmup": WARMUP, "n_trials": 2,
                    "progress": False, **kw}
            return run_search(**args)

        with pytest.raises(ValueError, match="n_trials must be an integer >= 0; got -1"):
            run(n_trials=-1)
        with pytest.raises(ValueError, match="max_retries must be an integer >= 0"):
            run(max_retries=-1)
        with pytest.raises(ValueError, match="parallel must be an integer >= 1"):
            run(parallel=0)
        with pytest.raises(ValueError, match=r"warmup\[1\] must be a strictly increasing"):
            run(warmup=[[160, 342, 740], [100, 342, 740]])
        with pytest.raises(ValueError, match="warmup points must be distinct"):
            run(warmup=[[160, 342, 740], [160, 342, 740]])
        used = fresh()
        used.tell([160, 342, 740], 1.0)
        with pytest.raises(ValueError, match="optimizer must be fresh"):
            run(optimizer=used)
        assert journal.trials() == []


def test_local_workers_killed_by_sigkill_are_retried(tmp_path):
    with Journal(tmp_path / "j.sqlite") as journal, make_executor("local", 2) as executor:
        result = run_search(KillOnceObjective(trial=2), fresh(), journal, executor, WARMUP[:3],
                            1, progress=False, poll_s=0.2)
    killed = next(t for t in result.trials if t.id == 2)
    assert (killed.status, killed.attempts, killed.failures) == ("done", 2, 1)
    assert result.n_done == 4


def test_kill_9_of_the_driver_then_resume_runs_no_done_trial_again(tmp_path):
    """A real crash: the driver process (local executor) is SIGKILLed mid-search."""
    script = Path(__file__).with_name("search_tasks.py")
    cmd = [sys.executable, str(script), str(tmp_path), "3", "2", "0.3"]
    path = tmp_path / "journal.sqlite"
    driver = subprocess.Popen(cmd)
    deadline = time.time() + 60
    while time.time() < deadline and n_done(path) < 2:
        time.sleep(0.05)
    driver.send_signal(signal.SIGKILL)
    driver.wait(10)
    time.sleep(1.0)  # the orphaned worker notices its driver is gone and exits
    with Journal(path) as journal:
        done_at_kill = {t.id for t in journal.completed()}
        total_at_kill = len(journal.trials())
    assert 2 <= len(done_at_kill) < 5 and total_at_kill < 6
    before = executions(tmp_path)
    assert all(before[i] == 1 for i in done_at_kill)
    workers = {int(p.name.split("-")[3]) for p in tmp_path.glob("start-*")}
    assert not [pid for pid in workers if running(pid)], "orphaned workers outlived the driver"

    subprocess.run(cmd, check=True, timeout=120)
    with Journal(path) as journal:
        trials = journal.trials()
    after = executions(tmp_path)
    assert [t.status for t in trials] == ["done"] * 5
    assert all(after[i] == 1 for i in done_at_kill)  # done trials never ran again
    assert all(after[t.id] >= 1 for t in trials)
    assert len({t.point for t in trials}) == 5
    assert max(t.objective for t in trials) == max(bump(t.point) for t in trials)


def running(pid):
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state != "Z"


def n_done(path):
    if not Path(path).exists():
        return 0
    try:
        with sqlite3.connect(f"file:{path}?mode=ro", uri=True) as conn:
            return conn.execute("SELECT COUNT(*) FROM trials WHERE status = 'done'").fetchone()[0]
    except sqlite3.OperationalError:  # not created yet
        return 0


def test_a_search_of_a_tiny_box_stops_when_every_point_is_used(tmp_path):
    bounds = [[0, 3], [1, 4]]  # 10 valid points
    optimizer = CurriculumBO(bounds, [1.0, 1.0], n_restarts=2, n_candidates=10)
    with Journal(tmp_path / "j.sqlite") as journal:
        result = run_search(lambda p, *_: {"objective": float(p[0] - p[1])}, optimizer, journal,
                            InlineExecutor(1), [[0, 1], [3, 4]], 20, progress=False)
    assert result.n_done == 10 and len({t.point for t in result.trials}) == 10


def test_status_hook_is_shown_with_the_trials_in_flight(tmp_path, capsys):
    seen = []

    def status(ids):
        seen.append(list(ids))
        return f"{len(ids)} busy"

    with Journal(tmp_path / "j.sqlite") as journal:
        run_search(bump_objective, fresh(), journal, InlineExecutor(1), WARMUP[:2], 1,
                   progress=True, status=status)
    assert seen and all(len(ids) == 1 for ids in seen)
    assert "1 busy" in capsys.readouterr().err


class ShipsFiles:
    """Returns its result files as bytes, as a trial on another machine would."""

    def __call__(self, point, trial_id, attempt):
        return {"objective": float(sum(point)), "artefacts": {"run_dir": f"trials/{trial_id}"},
                "files": {f"trials/{trial_id}/model.zip": bytes([trial_id]) * 10}}


def test_returned_files_are_written_by_the_driver_not_kept_in_the_journal(tmp_path):
    root = tmp_path / "search"
    with Journal(tmp_path / "j.sqlite") as journal:
        result = run_search(ShipsFiles(), fresh(), journal, InlineExecutor(1), WARMUP[:2], 0,
                            progress=False, files_root=root)
    for t in result.trials:
        assert (root / "trials" / str(t.id) / "model.zip").read_bytes() == bytes([t.id]) * 10
        assert "files" not in t.metrics


class EscapingFiles:
    def __call__(self, point, trial_id, attempt):
        return {"objective": 1.0, "files": {"../outside.zip": b"x"}}


def test_returned_files_must_stay_inside_the_root(tmp_path):
    with Journal(tmp_path / "j.sqlite") as journal:
        result = run_search(EscapingFiles(), fresh(), journal, InlineExecutor(1), WARMUP[:1], 0,
                            progress=False, files_root=tmp_path / "search", max_retries=1)
    # A trial whose files cannot be written is a failed attempt; the search itself goes on.
    assert result.n_failed == 1 and "inside" in result.trials[0].error
    assert not (tmp_path / "outside.zip").exists()
