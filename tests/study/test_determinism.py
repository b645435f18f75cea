"""Identical reruns of the whole study, end to end: the same config gives the same journal,
pick, evaluation numbers and report tables with ``--parallel`` 1 and 2, with the local and the
Ray executors, and after ``kill -9`` at four moments (baselines, search, evaluation, report)
followed by resumes.

Three studies of one small config (:data:`determinism_tools.OVERRIDES`, whose scores differ
between seeds and curricula, so a comparison can fail) run at once as ``bocurriculum run``
subprocesses, shared by every test of the module:

- ``local_p1``: the local executor, ``--parallel 1``, uninterrupted: the reference;
- ``ray_p2``: the Ray executor (a local Ray), ``--parallel 2``, uninterrupted;
- ``killed``: the local executor, SIGKILLed four times at moments read off the study
  directory, each time resumed with another ``--parallel`` (2, 1, 2, 1, then 2 to the end).

The baselines and search kills land while a training run holds a checkpoint and is
unfinished, so the resume continues that run from its checkpoint (replaying its envs'
episodes in progress). The last test checks one such run on its own, weights included.
"""

from __future__ import annotations

import io
import json
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest
from determinism_tools import (
    PRESET,
    Kill,
    baseline_dirs,
    checkpointed_unfinished,
    cli_command,
    journal_rows,
    journal_snapshot,
    kill9,
    run_with_kills,
    running_search_dirs,
    start,
    study_snapshot,
    subprocess_env,
    write_toml,
)

from bocurriculum.config import load_config
from bocurriculum.study import Study

pytestmark = [pytest.mark.slow, pytest.mark.timeout(900)]  # full studies: make test runs them, make test-fast leaves them out

STUDY_TIMEOUT_S = 600


def _baseline_mid_run_after_checkpoint(out: Path) -> bool:
    return bool(checkpointed_unfinished(baseline_dirs(out)))


def _search_mid_run_after_checkpoint(out: Path) -> bool:
    done = journal_rows(out, "SELECT 1 FROM runs WHERE status = 'done'")
    return bool(done) and bool(checkpointed_unfinished(running_search_dirs(out)))


def _evaluation_begun(out: Path) -> bool:
    return (out / "eval" / "summary.json").exists()


def _report_begun(out: Path) -> bool:
    return (out / "figures").is_dir() and not (out / "report.md").exists()


KILLS = (
    Kill("baselines", _baseline_mid_run_after_checkpoint, parallel=2),
    Kill("search", _search_mid_run_after_checkpoint, parallel=1),
    Kill("evaluation", _evaluation_begun, parallel=2),
    Kill("report", _report_begun, parallel=1),
)


@pytest.fixture(scope="module")
def studies(tmp_path_factory):
    root = tmp_path_factory.mktemp("determinism")
    config = write_toml(root / "study.toml")
    outs = {name: root / name / "study" for name in ("local_p1", "ray_p2", "killed")}
    procs = {"local_p1": start(cli_command(outs["local_p1"], config, 1, "local"),
                               root / "local_p1.log")}
    try:
        import ray  # noqa: F401
        procs["ray_p2"] = start(cli_command(outs["ray_p2"], config, 2, "ray"),
                                root / "ray_p2.log")
    except ImportError:
        outs.pop("ray_p2")
    t0 = time.time()
    try:
        kills = run_with_kills(outs["killed"], config, KILLS, final_parallel=2,
                               log=root / "killed.log", timeout_s=STUDY_TIMEOUT_S)
        for name, proc in procs.items():
            rc = proc.wait(max(STUDY_TIMEOUT_S - (time.time() - t0), 1))
            log = (root / f"{name}.log").read_text()
            assert rc == 0, f"study {name} failed (rc {rc}):\n{log[-3000:]}"
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                kill9(proc)
    return {"root": root, "config": config, "outs": outs, "kills": kills}


def _compare(a: dict, b: dict, names: tuple[str, str]) -> None:
    for part in ("journal", "best", "summary", "report"):
        assert a[part] == b[part], f"{part} differs between {names[0]} and {names[1]}"


def test_scores_differ_between_seeds_and_curricula(studies):
    """Guard of the comparisons below: values that are all equal would hide a difference."""
    ref = studies["outs"]["local_p1"]
    journal = journal_snapshot(ref)
    assert all(t[4] == "done" for t in journal["trials"])
    values = [r[3] for r in journal["runs"]]
    # 2 seeds for the first trial, 1 for the other two, 2 confirmation trials x 1 seed
    assert len(values) == 6 and len(set(values)) > 2, values
    summary = json.loads((ref / "eval" / "summary.json").read_text())
    hard = [labels["hard"]["return_mean"] for seeds in summary.values()
            for labels in seeds.values()]
    assert len(hard) == 6 and len(set(hard)) > 2, hard
    report = study_snapshot(ref)["report"]  # the normalised report keeps every result table
    assert "Wall-clock" not in report and "Run time (s)" not in report
    for heading in ("## Schemes compared over training seeds", "## Table I", "## Table II",
                    "## Search and confirmation trials"):
        assert heading in report
    assert report.count("\n| ") > 40


def test_ray_with_parallel_2_gives_what_local_with_parallel_1_gives(studies):
    outs = studies["outs"]
    if "ray_p2" not in outs:
        pytest.skip("ray is not installed")
    log = (studies["root"] / "ray_p2.log").read_text()
    assert "Started a local Ray instance" in log, "the ray study did not start Ray"
    _compare(study_snapshot(outs["ray_p2"]), study_snapshot(outs["local_p1"]),
             ("ray_p2", "local_p1"))


def test_kill_9_at_four_moments_and_resume_give_the_uninterrupted_results(studies):
    kills = studies["kills"]
    cfg = load_config(PRESET, str(studies["config"]))
    n_baselines = 2 * len(cfg.seed_plan().final)
    n_jobs = len(Study(cfg, studies["outs"]["killed"]).evaluation_jobs())
    assert [k["name"] for k in kills] == [k.name for k in KILLS]
    by = {k["name"]: k for k in kills}
    # each kill came in the middle of its step; the training kills mid-run, after a checkpoint
    assert by["baselines"]["baselines_done"] < n_baselines and by["baselines"]["runs_done"] == 0
    assert by["search"]["baselines_done"] == n_baselines and not by["search"]["best"]
    assert by["search"]["runs_done"] >= 1
    assert by["evaluation"]["best"] and 0 < by["evaluation"]["eval_jobs"] < n_jobs
    assert by["report"]["eval_jobs"] == n_jobs and not by["report"]["report"]
    assert by["baselines"]["resumable_checkpoints"] and by["search"]["resumable_checkpoints"]
    for k in kills:
        assert not k["orphans"], f"processes outlived the killed study: {k}"
    killed = studies["outs"]["killed"]
    # the search kill interrupted a run, which the resume redid
    interrupted = journal_rows(killed, "SELECT trial, seed, attempts, error FROM runs "
                                       "WHERE error LIKE 'interrupted%'")
    assert interrupted and all(a >= 2 for _, _, a, _ in interrupted), interrupted
    # attempts differ (interrupted attempts count): the report's Attempts column is left out
    drop = ("Attempts",)
    _compare(study_snapshot(killed, drop), study_snapshot(studies["outs"]["local_p1"], drop),
             ("killed", "local_p1"))


# ------------------------------------------------------------------ resume from checkpoint
def _policy_tensors(model_zip: Path) -> dict:
    import torch

    with zipfile.ZipFile(model_zip) as z:
        state = torch.load(io.BytesIO(z.read("policy.pth")), map_location="cpu")
    return {k: v.numpy().tolist() for k, v in state.items()}


def _train_code(config: Path, seed: int, run_dir: Path) -> str:
    """The study's own entry point of a final-comparison run, as a worker runs it."""
    return ("from bocurriculum.config import load_config; "
            "from bocurriculum.study.pipeline import _train_scheme; "
            f"cfg = load_config({PRESET!r}, {str(config)!r}); "
            f"_train_scheme(cfg.to_dict(), 'default', {seed}, {str(run_dir)!r})")


def test_a_run_killed_after_its_checkpoint_resumes_to_the_uninterrupted_result(studies):
    """PPO-Default's first final seed of the reference study, trained again, killed once its
    first checkpoint is written, and resumed: the same episodes, validations and weights."""
    config = studies["config"]
    seed = load_config(PRESET, str(config)).seed_plan().final[0]
    ref = studies["outs"]["local_p1"] / "runs" / "default" / f"seed_{seed:02d}"
    run_dir = studies["root"] / "resumed_run"
    log = studies["root"] / "resumed_run.log"
    proc = start([sys.executable, "-c", _train_code(config, seed, run_dir)], log)
    deadline = time.time() + 120
    while not (run_dir / "checkpoint" / "state.json").exists():
        if proc.poll() is not None or time.time() > deadline:
            kill9(proc)
            pytest.fail(f"no checkpoint before the run ended or 120 s passed:\n{log.read_text()}")
        time.sleep(0.02)
    kill9(proc)
    if (run_dir / "summary.json").exists():
        pytest.fail("the run finished before the kill")
    done = subprocess.run([sys.executable, "-c", _train_code(config, seed, run_dir)],
                          check=False, env=subprocess_env(), timeout=120,
                          capture_output=True, text=True)
    if done.returncode != 0:
        pytest.fail(f"the resumed run failed:\n{done.stdout[-2000:]}{done.stderr[-2000:]}")
    if json.loads((run_dir / "summary.json").read_text())["resumed"] < 1:
        pytest.fail("the run did not resume from its checkpoint")
    assert (run_dir / "episodes.csv").read_text() == (ref / "episodes.csv").read_text()
    assert (run_dir / "evaluations.csv").read_text() == (ref / "evaluations.csv").read_text()
    assert _policy_tensors(run_dir / "model_final.zip") == _policy_tensors(ref / "model_final.zip")
