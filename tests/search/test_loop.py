import json
import signal
import sqlite3
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from search_tasks import (
    BOTH_BOUNDS,
    BOTH_LENGTH_SCALES,
    DRIVER_SEEDS,
    CountingObjective,
    FlakyObjective,
    InlineExecutor,
    InterruptAt,
    KillOnceObjective,
    NoisyObjective,
    bump,
    bump_objective,
    driver_optimizer,
    noisy_bump,
)

from bocurriculum.executors import make_executor
from bocurriculum.search import (
    CurriculumBO,
    Journal,
    JournalConfigError,
    fit_optimizer,
    rank_trials,
    run_confirmation,
    run_search,
    select_confirmed,
    trial_noise,
    warmup_points,
)

WARMUP = warmup_points(BOTH_BOUNDS, 5)


def fresh(**kwargs):
    return CurriculumBO(BOTH_BOUNDS, BOTH_LENGTH_SCALES, **{"n_restarts": 10, **kwargs})


def cheap(**kwargs):
    return CurriculumBO(BOTH_BOUNDS, BOTH_LENGTH_SCALES,
                        **{"n_restarts": 4, "n_candidates": 300, "gp_restarts": 0, **kwargs})


def executions(root):
    """(trial, seed) -> number of finished executions, from CountingObjective's files."""
    return Counter((int(p.name.split("-")[1]), int(p.name.split("-")[2]))
                   for p in Path(root).glob("finish-*"))


def snapshot(journal):
    """Everything a journal says about the search's results (no timings, no attempts)."""
    return [(t.id, t.phase, t.point, t.seeds, t.status, t.objective, t.stderr,
             tuple((r.seed, r.status, r.value) for r in t.runs)) for t in journal.trials()]


def assert_follows_the_batch_rule(trials, template, batch):
    """BO trial n is what a fresh GP told the done trials <= n - batch asks, with the trials
    n - batch + 1 .. n - 1 pending and the failed ones <= n - batch excluded."""
    search = [t for t in trials if t.phase in ("warmup", "bo")]
    for t in search:
        if t.phase != "bo":
            continue
        n = t.id
        told = [s for s in search if s.id <= n - batch]
        opt = fit_optimizer(template, told)
        assert opt.n_observations == sum(len(s.values) for s in told if s.status == "done")
        asked = opt.ask(1, pending=[list(s.point) for s in search if n - batch < s.id < n],
                        exclude=[list(s.point) for s in told if s.status == "failed"])
        assert asked == [list(t.point)], f"BO trial {n} does not follow the batch rule"


def test_warmup_then_bo_finds_the_bump(tmp_path, capsys):
    with Journal(tmp_path / "j.sqlite") as journal:
        result = run_search(bump_objective, fresh(), journal, InlineExecutor(1), WARMUP, 14,
                            progress=True)
    assert [t.phase for t in result.trials] == ["warmup"] * 5 + ["bo"] * 14
    assert [list(t.point) for t in result.trials[:5]] == WARMUP
    assert result.n_done == 19 and result.n_failed == 0
    assert all(t.seeds == (0,) and t.stderr == 0.0 for t in result.trials)
    assert len({t.point for t in result.trials}) == 19
    # the recommendation is the top of the posterior-mean ranking of every done trial
    assert result.best == result.ranked[0][0] and len(result.ranked) == 19
    means = [m for _, m in result.ranked]
    assert means == sorted(means, reverse=True)
    assert result.best.objective >= 97.0 and bump(result.best.point) >= 97.0
    assert result.best.metrics == {"curve": [1.0, 2.0], "trial": result.best.id, "seed": 0}
    json.dumps(result.to_dict())
    assert "search" in capsys.readouterr().err  # the progress bar


@pytest.mark.parametrize("batch", [1, 2])
def test_each_bo_trial_sees_exactly_the_trials_the_batch_rule_allows(tmp_path, monkeypatch,
                                                                    batch):
    calls = []
    ask = CurriculumBO.ask

    def spy(self, n=1, pending=None, exclude=None):
        calls.append((len({tuple(p) for p in self.X.tolist()}), len(pending or [])))  # trials told
        return ask(self, n, pending=pending, exclude=exclude)

    monkeypatch.setattr(CurriculumBO, "ask", spy)
    executor = InlineExecutor(2, salt=3)
    with Journal(tmp_path / "j.sqlite") as journal:
        result = run_search(bump_objective, cheap(), journal, executor, WARMUP[:3], 4,
                            seeds=(0, 1), batch=batch, progress=False)
    assert executor.max_in_flight == 2
    # BO trials 4..7: told the trials <= n - batch, the batch - 1 before n pending
    assert calls == [(n - batch, batch - 1) for n in range(4, 8)]
    assert result.n_done == 7 and len({t.point for t in result.trials}) == 7
    assert_follows_the_batch_rule(result.trials, cheap(), batch)


@pytest.mark.slow  # two multi-process searches with delays that force the finishing order
def test_the_journal_does_not_depend_on_parallel_or_the_finish_order(tmp_path):
    """Local workers, and a slow run that makes trial 2 finish before trial 1 in one search
    and after it in the other: the same journal for parallel 2 (twice) and parallel 1."""
    def search(name, parallel, slow, batch=1, seeds=(0, 1)):
        with Journal(tmp_path / f"{name}.sqlite") as journal, \
                make_executor("local", parallel) as executor:
            run_search(NoisyObjective(sd=20.0, slow=slow, delay_s=2.0), cheap(), journal,
                       executor, WARMUP[:2], 2, seeds=seeds, batch=batch, progress=False,
                       poll_s=0.05)
            trials = journal.trials()
            finished = [t.id for t in sorted(trials, key=lambda t: t.finished) if t.id <= 2]
            return snapshot(journal), finished, trials

    a, order_a, trials = search("a", 2, slow=((1, 0),))
    b, order_b, _ = search("b", 2, slow=())
    assert order_a == [2, 1] and order_b == [1, 2]  # the warm-up order really varies ...
    assert a == b  # ... and it changes nothing
    assert search("c", 1, slow=())[0] == a
    assert [t.status for t in trials] == ["done"] * 4
    assert [t.phase for t in trials] == ["warmup", "warmup", "bo", "bo"]
    for t in trials:  # each run's value is the objective's, the trial's is their mean
        assert t.values == tuple(noisy_bump(t.point, s, 20.0) for s in t.seeds)
        assert t.objective == pytest.approx(np.mean(t.values))
        assert t.stderr == pytest.approx(np.std(t.values, ddof=1) / np.sqrt(2))
    assert_follows_the_batch_rule(trials, cheap(), batch=1)

    # batch 2: BO trial 3 starts while trial 2 runs; still one result
    two, order, trials2 = search("d", 2, slow=((1, 0),), batch=2, seeds=(0,))
    assert order == [2, 1]
    assert search("e", 1, slow=(), batch=2, seeds=(0,))[0] == two
    assert_follows_the_batch_rule(trials2, cheap(), batch=2)


@pytest.mark.parametrize("batch", [1, 2, 3])
def test_in_process_finish_orders_give_one_journal(tmp_path, batch):
    """The same check, cheaper and with more orders: calls finish in a random order."""
    snaps = []
    for i, (parallel, salt) in enumerate([(1, None), (2, 0), (3, 1), (4, 2)]):
        with Journal(tmp_path / f"{i}.sqlite") as journal:
            run_search(NoisyObjective(sd=20.0), cheap(), journal, InlineExecutor(parallel, salt),
                       WARMUP[:3], 4, seeds=(0, 1), first_seeds=(0, 1, 2), batch=batch,
                       progress=False)
            snaps.append(snapshot(journal))
            trials = journal.trials()
    assert all(s == snaps[0] for s in snaps[1:])
    assert trials[0].seeds == (0, 1, 2) and all(t.seeds == (0, 1) for t in trials[1:])
    assert_follows_the_batch_rule(trials, cheap(), batch)


def test_failed_runs_are_retried_then_given_up_and_the_search_goes_on(tmp_path):
    with Journal(tmp_path / "j.sqlite") as journal:
        result = run_search(FlakyObjective(fail_trials=(2, 4), n_fail=1), cheap(), journal,
                            InlineExecutor(1), WARMUP[:3], 3, max_retries=1, progress=False)
        assert (journal.get(2).attempts, journal.get(2).status) == (2, "done")
        assert (journal.get(4).attempts, journal.get(4).failures) == (2, 1)
        assert result.n_done == 6
    with Journal(tmp_path / "k.sqlite") as journal:
        result = run_search(FlakyObjective(fail_trials=(2,), n_fail=99), cheap(), journal,
                            InlineExecutor(1), WARMUP[:3], 3, max_retries=2, progress=False)
    failed = [t for t in result.trials if t.status == "failed"]
    assert [(t.id, t.attempts, t.failures) for t in failed] == [(2, 3, 3)]
    assert "flaky failure of trial 2 seed 0 attempt 3" in failed[0].error
    # a failed warm-up trial is not replaced: still just the 3 BO trials
    assert result.n_done == 5 and len(result.trials) == 6
    assert failed[0].point not in {t.point for t in result.trials if t.status == "done"}
    assert failed[0] not in [t for t, _ in result.ranked]


def test_one_seed_failing_for_good_fails_its_trial_and_stops_its_siblings(tmp_path):
    with Journal(tmp_path / "j.sqlite") as journal:
        result = run_search(FlakyObjective(fail_trials=(1,), n_fail=99, fail_seeds=(1,)),
                            cheap(), journal, InlineExecutor(1), WARMUP[:2], 1,
                            seeds=(0, 1, 2), max_retries=1, progress=False)
    first = result.trials[0]
    assert first.status == "failed" and first.error.startswith("seed 1: ")
    # seed 0 ran before the failure; seed 2 never started
    assert [(r.seed, r.status, r.attempts) for r in first.runs] == [
        (0, "done", 1), (1, "failed", 2), (2, "pending", 0)]
    assert [t.status for t in result.trials[1:]] == ["done", "done"]


def test_a_bo_trial_that_fails_for_good_is_replaced(tmp_path):
    with Journal(tmp_path / "j.sqlite") as journal:
        result = run_search(FlakyObjective(fail_trials=(4, 6), n_fail=99), cheap(), journal,
                            InlineExecutor(1), WARMUP[:3], 3, max_retries=0, progress=False)
    bo = [t for t in result.trials if t.phase == "bo"]
    assert [(t.id, t.status) for t in bo] == [(4, "failed"), (5, "done"), (6, "failed"),
                                              (7, "done"), (8, "done")]
    assert sum(t.status == "done" for t in bo) == 3  # n_trials done BO trials in the end
    assert len({t.point for t in result.trials}) == len(result.trials)  # failed never re-asked
    assert_follows_the_batch_rule(result.trials, cheap(), batch=1)


def test_replacements_are_capped_at_n_trials(tmp_path):
    with Journal(tmp_path / "j.sqlite") as journal:
        result = run_search(FlakyObjective(fail_trials=tuple(range(3, 20)), n_fail=99),
                            cheap(), journal, InlineExecutor(1), WARMUP[:2], 2, max_retries=0,
                            progress=False)
    bo = [t for t in result.trials if t.phase == "bo"]
    assert len(bo) == 4 and all(t.status == "failed" for t in bo)
    assert result.n_done == 2 and result.best in result.trials[:2]


@pytest.mark.parametrize(("returned", "message"), [
    ({"objective": float("nan")}, "must be a finite number; got nan"),
    ({"objective": True}, "must be a finite number; got True"),
    ({"score": 1.0}, "dict with an 'objective' key"),
    (3.0, "dict with an 'objective' key"),
    ({"objective": 1.0, "artefacts": ["a"]}, "'artefacts' must be a mapping"),
])
def test_invalid_results_count_as_failed_attempts(tmp_path, returned, message):
    with Journal(tmp_path / "j.sqlite") as journal:
        result = run_search(lambda *a: returned, cheap(), journal, InlineExecutor(1),
                            WARMUP[:1], 0, max_retries=1, progress=False)
    (trial,) = result.trials
    assert trial.status == "failed" and trial.attempts == 2 and message in trial.error
    assert result.best is None and result.ranked == ()


@pytest.mark.parametrize("stop", [(1, 1), (7, 0)], ids=["warmup-seed", "bo"])
def test_resume_redoes_the_interrupted_run_and_no_done_one(tmp_path, stop):
    path, root = tmp_path / "j.sqlite", tmp_path / "runs"
    root.mkdir()
    counting = CountingObjective(str(root), sd=20.0)
    kw = {"seeds": (0,), "first_seeds": (0, 1, 2), "progress": False}
    with Journal(path) as journal, pytest.raises(KeyboardInterrupt):
        run_search(InterruptAt(*stop, counting), cheap(), journal, InlineExecutor(1), WARMUP,
                   4, **kw)
    with Journal(path) as journal:
        assert journal.run(*stop).status == "running"
        done_before = {(r.trial, r.seed) for r in journal.runs(status="done")}
    with Journal(path) as journal:
        result = run_search(counting, cheap(), journal, InlineExecutor(1), WARMUP, 4, **kw)
        assert journal.run(*stop).attempts == 2 and journal.run(*stop).failures == 0
        resumed = snapshot(journal)
    runs = {(t.id, s) for t in result.trials for s in t.seeds}
    assert len(runs) == 3 + 4 + 4 and done_before < runs
    assert executions(root) == Counter(runs)  # each run ran to the end exactly once
    assert result.n_done == 9
    # the same journal as a search that was never interrupted
    (tmp_path / "ref").mkdir()
    with Journal(tmp_path / "ref.sqlite") as journal:
        run_search(CountingObjective(str(tmp_path / "ref"), sd=20.0), cheap(), journal,
                   InlineExecutor(1), WARMUP, 4, **kw)
        assert snapshot(journal) == resumed
    # a finished search rerun does nothing and picks the same best
    before = executions(root)
    with Journal(path) as journal:
        again = run_search(counting, cheap(), journal, InlineExecutor(1), WARMUP, 4, **kw)
    assert executions(root) == before and again.best == result.best


def test_resume_with_another_config_is_refused(tmp_path):
    path = tmp_path / "j.sqlite"
    kw = {"progress": False, "config": {"preset": "quick"}}
    with Journal(path) as journal:
        run_search(bump_objective, cheap(), journal, InlineExecutor(1), WARMUP[:2], 1, **kw)
    for change, key in [({"optimizer": cheap(ucb_lambda=3.1)}, "this run has {.*'ucb_lambda': 3.1"),
                        ({"optimizer": cheap(prior_mean="zero")},
                         "this run has {.*'prior_mean': 'zero'"),
                        ({"config": {"preset": "paper"}},
                         "objective: journal has {'preset': 'quick'}, this run has {'preset'"),
                        ({"seeds": (0, 1)}, r"seeds: journal has \[0\], this run has \[0, 1\]"),
                        ({"first_seeds": (0, 1, 2)}, r"first_seeds: journal has \[0\], this"),
                        ({"batch": 2}, "batch: journal has 1, this run has 2"),
                        ({"warmup": WARMUP[1:3]}, r"warmup: journal has \[\[160")]:
        args = {"objective": bump_objective, "optimizer": cheap(), "journal": None,
                "executor": InlineExecutor(1), "warmup": WARMUP[:2], "n_trials": 1, **kw,
                **change}
        with Journal(path) as journal, pytest.raises(JournalConfigError, match=key):
            run_search(**{**args, "journal": journal})
    with Journal(path) as journal:  # parallel and n_trials may change
        result = run_search(bump_objective, cheap(), journal, InlineExecutor(2), WARMUP[:2], 2,
                            parallel=2, **kw)
    assert [t.phase for t in result.trials] == ["warmup", "warmup", "bo", "bo"]


def test_invalid_arguments_are_rejected(tmp_path):
    with Journal(tmp_path / "j.sqlite") as journal:
        def run(**kw):
            args = {"objective": bump_objective, "optimizer": cheap(), "journal": journal,
                    "executor": InlineExecutor(1), "warmup": WARMUP, "n_trials": 2,
                    "progress": False, **kw}
            return run_search(**args)

        with pytest.raises(ValueError, match="n_trials must be an integer >= 0; got -1"):
            run(n_trials=-1)
        with pytest.raises(ValueError, match="max_retries must be an integer >= 0"):
            run(max_retries=-1)
        with pytest.raises(ValueError, match="parallel must be an integer >= 1"):
            run(parallel=0)
        with pytest.raises(ValueError, match="poll_s must be a finite number > 0"):
            run(poll_s=0)
        with pytest.raises(ValueError, match=r"warmup\[1\] must be a strictly increasing"):
            run(warmup=[[160, 342, 740], [100, 342, 740]])
        with pytest.raises(ValueError, match="warmup points must be distinct"):
            run(warmup=[[160, 342, 740], [160, 342, 740]])
        with pytest.raises(ValueError, match="warmup must hold at least one point"):
            run(warmup=[])
        for seeds in ([], [0, 0], [-1], [1.5]):
            with pytest.raises(ValueError, match="seeds must be distinct integers >= 0"):
                run(seeds=seeds)
        with pytest.raises(ValueError, match="first_seeds must be distinct integers"):
            run(first_seeds=[2, 2])
        with pytest.raises(ValueError, match=r"batch must be an integer in \[1, 5\]"):
            run(batch=6)
        with pytest.raises(ValueError, match=r"batch must be an integer in \[1, 5\]"):
            run(batch=0)
        used = cheap()
        used.tell([160, 342, 740], 1.0)
        with pytest.raises(ValueError, match="optimizer must be fresh"):
            run(optimizer=used)
        assert journal.trials() == []


def test_local_workers_killed_by_sigkill_are_retried(tmp_path):
    with Journal(tmp_path / "j.sqlite") as journal, make_executor("local", 2) as executor:
        result = run_search(KillOnceObjective(trial=2), cheap(), journal, executor, WARMUP[:3],
                            1, progress=False, poll_s=0.1)
    killed = next(t for t in result.trials if t.id == 2)
    assert (killed.status, killed.attempts, killed.failures) == ("done", 2, 1)
    assert "SIGKILL" in killed.runs[0].error  # the failed attempt's error is kept
    assert killed.objective == bump(killed.point)
    assert result.n_done == 4


@pytest.mark.slow  # a search driver in a subprocess, killed and resumed
def test_kill_9_of_the_driver_then_resume_runs_no_done_run_again(tmp_path):
    """A real crash: the driver process (local executor, 2 workers) is SIGKILLed mid-search."""
    script = Path(__file__).with_name("search_tasks.py")
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    cmd = [sys.executable, str(script), str(run_dir), "3", "2", "0.3", "20", "2"]
    path = run_dir / "journal.sqlite"
    driver = subprocess.Popen(cmd)
    deadline = time.time() + 60
    while time.time() < deadline and n_done(path) < 2:
        time.sleep(0.05)
    driver.send_signal(signal.SIGKILL)
    driver.wait(10)
    time.sleep(1.0)  # the orphaned workers notice their driver is gone and exit
    with Journal(path) as journal:
        done_at_kill = {(r.trial, r.seed) for r in journal.runs(status="done")}
        trials_at_kill = len(journal.trials(status="done"))
    assert 2 <= trials_at_kill < 5
    before = executions(run_dir)
    assert all(before[k] == 1 for k in done_at_kill)
    workers = {int(p.name.split("-")[4]) for p in run_dir.glob("start-*")}
    assert not [pid for pid in workers if running(pid)], "orphaned workers outlived the driver"

    subprocess.run(cmd, check=True, timeout=120)
    with Journal(path) as journal:
        trials = journal.trials()
        resumed = snapshot(journal)
    after = executions(run_dir)
    assert [t.status for t in trials] == ["done"] * 5
    assert all(after[k] == 1 for k in done_at_kill)  # done runs never ran again
    assert set(after) == {(t.id, s) for t in trials for s in t.seeds}
    # the crash changed nothing: the journal of an uninterrupted search of the same config
    ref_dir = tmp_path / "ref"
    ref_dir.mkdir()
    with Journal(ref_dir / "journal.sqlite") as journal:
        run_search(CountingObjective(str(ref_dir), 0.0, 20.0), driver_optimizer(), journal,
                   InlineExecutor(1), warmup_points(BOTH_BOUNDS, 3), 2, progress=False,
                   **DRIVER_SEEDS)
        assert snapshot(journal) == resumed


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


def test_status_hook_is_shown_with_the_runs_in_flight(tmp_path, capsys):
    seen = []

    def status(keys):
        seen.append(list(keys))
        return f"{len(keys)} busy"

    with Journal(tmp_path / "j.sqlite") as journal:
        run_search(bump_objective, cheap(), journal, InlineExecutor(2), WARMUP[:2], 1,
                   seeds=(0, 1), progress=True, status=status)
    assert seen and all(1 <= len(keys) <= 2 for keys in seen)
    assert [(1, 0), (1, 1)] in seen  # (trial, seed) pairs, sorted
    assert {k for keys in seen for k in keys} == {(t, s) for t in (1, 2, 3) for s in (0, 1)}
    assert "2 busy" in capsys.readouterr().err


class ShipsFiles:
    """Returns its result files as bytes, as a run on another machine would."""

    def __call__(self, point, trial_id, seed, attempt):
        rel = f"trials/{trial_id}/seed_{seed}"
        return {"objective": float(sum(point) + seed), "artefacts": {"run_dir": rel},
                "files": {f"{rel}/model.zip": bytes([trial_id, seed]) * 10}}


def test_returned_files_are_written_by_the_driver_not_kept_in_the_journal(tmp_path):
    root = tmp_path / "search"
    with Journal(tmp_path / "j.sqlite") as journal:
        result = run_search(ShipsFiles(), cheap(), journal, InlineExecutor(1), WARMUP[:2], 0,
                            seeds=(0, 1), progress=False, files_root=root)
    for t in result.trials:
        for r in t.runs:
            path = root / "trials" / str(t.id) / f"seed_{r.seed}" / "model.zip"
            assert path.read_bytes() == bytes([t.id, r.seed]) * 10
            assert "files" not in r.metrics
            assert r.artefacts == {"run_dir": f"trials/{t.id}/seed_{r.seed}"}
    assert not list(root.rglob("*.part"))


class EscapingFiles:
    def __call__(self, point, trial_id, seed, attempt):
        return {"objective": 1.0, "files": {"../outside.zip": b"x"}}


def test_returned_files_must_stay_inside_the_root(tmp_path):
    with Journal(tmp_path / "j.sqlite") as journal:
        result = run_search(EscapingFiles(), cheap(), journal, InlineExecutor(1), WARMUP[:1], 0,
                            progress=False, files_root=tmp_path / "search", max_retries=1)
    # A run whose files cannot be written is a failed attempt; the search itself goes on.
    assert result.n_failed == 1 and "inside" in result.trials[0].error
    assert not (tmp_path / "outside.zip").exists()


# -------------------------------------------------- measured noise, ranking, confirmation

def journal_trials(path, points, seeds, values):
    """Done trials written through a real journal: ``values[i][k]`` of seed ``seeds[i][k]``."""
    with Journal(path) as j:
        for p, ss, vs in zip(points, seeds, values):
            tid = j.add_trial("bo", p, ss)
            for s, v in zip(ss, vs):
                j.mark_running(tid, s)
                j.mark_done(tid, s, float(v))
        return j.trials()


def test_trial_noise_measures_the_seed_noise_within_a_factor_2(tmp_path):
    sd = 20.0
    rng = np.random.default_rng(11)
    points = warmup_points(BOTH_BOUNDS, 8)
    values = [[bump(p) + sd * rng.standard_normal() for _ in range(3)] for p in points]
    trials = journal_trials(tmp_path / "j.sqlite", points, [(0, 1, 2)] * 8, values)
    pooled, per_trial = trial_noise(trials)
    assert sd / 2 <= np.sqrt(pooled) <= 2 * sd
    np.testing.assert_allclose(per_trial, pooled / 3)  # the noise of a 3-seed mean
    # the GP of the search's trial-mean model (the paper's) uses it, as fixed noise
    template = cheap(seed_model=False)
    opt = fit_optimizer(template, trials)
    assert template.n_observations == 0 and opt.n_observations == 8
    assert opt.noise_source == "given"
    np.testing.assert_allclose(opt.noise_var, per_trial, rtol=1e-6)
    np.testing.assert_allclose(opt.y, [np.mean(v) for v in values])
    assert sd / 2 <= np.sqrt(opt.noise_var[0] * 3) <= 2 * sd


def test_trial_noise_pools_only_replicated_trials(tmp_path):
    trials = journal_trials(tmp_path / "j.sqlite", [[160, 342, 740], [180, 366, 760],
                                                    [200, 390, 780]],
                            [(0, 1, 2), (0,), (0, 1)], [[1.0, 3.0, 5.0], [7.0], [2.0, 4.0]])
    pooled, per_trial = trial_noise(trials)
    assert pooled == pytest.approx((8.0 + 2.0) / 3)  # sum of squares over 2 + 1 dof
    np.testing.assert_allclose(per_trial, [pooled / 3, pooled, pooled / 2])
    single = journal_trials(tmp_path / "k.sqlite", [[160, 342, 740], [180, 366, 760]],
                            [(0,), (0,)], [[1.0], [2.0]])
    assert trial_noise(single) == (None, [None, None])
    assert fit_optimizer(cheap(seed_model=False), single).noise_source == "fitted"  # no replicates
    assert fit_optimizer(cheap(), single).noise_source == "fitted"  # nor with seed labels
    assert fit_optimizer(cheap(), []).n_observations == 0


def test_ranking_and_confirmation(tmp_path):
    calls = []

    def objective(point, trial_id, seed, attempt):
        calls.append((trial_id, seed))
        return {"objective": noisy_bump(point, seed, 5.0)}

    path = tmp_path / "j.sqlite"
    with Journal(path) as journal:
        result = run_search(objective, cheap(), journal, InlineExecutor(1), WARMUP[:3], 3,
                            seeds=(0, 1), progress=False)
        ranked = rank_trials(cheap(), journal.trials())
        assert [(t.id, m) for t, m in ranked] == [(t.id, m) for t, m in result.ranked]
        assert {t.id for t, _ in ranked} == {1, 2, 3, 4, 5, 6}
        top = [list(t.point) for t, _ in ranked[:2]]
        n_search = len(calls)
        confirmed = run_confirmation(objective, journal, InlineExecutor(2), top, [10, 11, 12],
                                     progress=False)
        assert [list(t.point) for t in confirmed] == top
        assert all(t.phase == "confirm" and t.seeds == (10, 11, 12) and t.status == "done"
                   for t in confirmed)
        assert sorted(calls[n_search:]) == sorted((t.id, s) for t in confirmed
                                                  for s in (10, 11, 12))
        pick = select_confirmed(confirmed)
        assert pick.objective == max(t.objective for t in confirmed)
        # confirmation trials are not search trials: not ranked, and no new BO trials
        assert {t.id for t, _ in rank_trials(cheap(), journal.trials())} == {1, 2, 3, 4, 5, 6}
    n_all = len(calls)
    with Journal(path) as journal:  # a resume reuses everything
        again = run_confirmation(objective, journal, InlineExecutor(1), top, [10, 11, 12],
                                 progress=False)
        assert [t.id for t in again] == [t.id for t in confirmed]
        rerun = run_search(objective, cheap(), journal, InlineExecutor(1), WARMUP[:3], 5,
                           seeds=(0, 1), progress=False)
        assert len(rerun.trials) == 8 and len(calls) == n_all
        with pytest.raises(ValueError, match="confirmation trials of other points or seeds"):
            run_confirmation(objective, journal, InlineExecutor(1), top[::-1], [10, 11, 12],
                             progress=False)
        with pytest.raises(ValueError, match="confirmation trials of other points or seeds"):
            run_confirmation(objective, journal, InlineExecutor(1), top, [10, 11],
                             progress=False)


def test_select_confirmed_takes_the_best_mean_and_the_earlier_on_ties(tmp_path):
    trials = journal_trials(tmp_path / "j.sqlite", [[160, 342, 740], [180, 366, 760],
                                                    [200, 390, 780]],
                            [(5, 6)] * 3, [[1.0, 3.0], [4.0, 0.0], [0.0, 1.0]])
    assert select_confirmed(trials).id == 1  # means 2, 2, 0.5: the tie goes to the earlier
    assert select_confirmed(trials[1:]).id == 2
    assert select_confirmed([]) is None


def test_a_random_search_trial_that_fails_for_good_is_replaced_by_the_next_draw(tmp_path):
    from bocurriculum.search.loop import run_random_search
    from bocurriculum.search.space import random_points

    bounds = [[150, 250], [330, 450], [730, 830]]

    def draw(n):
        return random_points(bounds, n, 0)

    with Journal(tmp_path / "j.sqlite") as journal:
        # trials 1 and 3 fail on every attempt
        trials = run_random_search(FlakyObjective(fail_trials=(1, 3), n_fail=99), journal,
                                   InlineExecutor(1), draw, 3, [0], max_retries=0,
                                   progress=False)
        assert [(t.id, t.status) for t in trials] == [(1, "failed"), (2, "done"),
                                                      (3, "failed"), (4, "done"), (5, "done")]
        assert [list(t.point) for t in trials] == draw(5)  # the same sequence, extended
        again = run_random_search(FlakyObjective(fail_trials=(1, 3), n_fail=99), journal,
                                  InlineExecutor(1), draw, 3, [0], max_retries=0,
                                  progress=False)
        assert [t.id for t in again] == [1, 2, 3, 4, 5]  # a resume adds nothing
        capped = run_random_search(FlakyObjective(fail_trials=tuple(range(1, 99)), n_fail=99),
                                   Journal(tmp_path / "k.sqlite"), InlineExecutor(1), draw, 2,
                                   [0], max_retries=0, progress=False)
        assert len(capped) == 4 and all(t.status == "failed" for t in capped)
