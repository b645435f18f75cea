"""The smoke preset end to end, resume after a kill, and reuse of finished work."""

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from bocurriculum.config import load_config
from bocurriculum.errors import ResumeError
from bocurriculum.evaluation import read_csv
from bocurriculum.study import Study, run_study

CFG = load_config("smoke")


def _done_trials(journal: Path) -> int:
    if not journal.exists():
        return 0
    try:
        with sqlite3.connect(journal) as conn:
            return conn.execute("SELECT COUNT(*) FROM trials WHERE status='done'").fetchone()[0]
    except sqlite3.Error:
        return 0


@pytest.fixture(scope="module")
def study_dir(tmp_path_factory):
    """A smoke study killed during its search, then resumed to the end."""
    out = tmp_path_factory.mktemp("smoke") / "study"
    proc = subprocess.Popen(
        [sys.executable, "-m", "bocurriculum.cli", "run", "--preset", "smoke", "--out", str(out),
         "--quiet"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 300
    while time.time() < deadline and _done_trials(out / "search" / "journal.sqlite") < 1:
        time.sleep(0.5)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert (out / "default" / "summary.json").exists()
    assert not (out / "search" / "best.json").exists()
    before = {p: os.path.getmtime(out / p / "summary.json") for p in ("default", "manual")}
    run_study(CFG, out, progress=False)
    return out, before


def test_every_artefact_present_and_well_formed(study_dir):
    out, _ = study_dir
    for name in ["study.json", "report.md", "report.html", "search/journal.sqlite",
                 "search/best.json", "search/posterior.npz", "eval/summary.json",
                 "eval/bo_hard.gif", "default/model_best.zip", "manual/episodes.csv"]:
        assert (out / name).exists(), name
    summary = json.loads((out / "eval" / "summary.json").read_text())
    assert set(summary) == {"default", "manual", "bo"}
    for scheme in summary:
        assert {"easy", "hard", "hard_stochastic", *(f"bucket{i}" for i in range(1, 6))} == set(
            summary[scheme])
    # Paired: every scheme met the very same test episodes.
    seeds = {s: [r.seed for r in read_csv(out / "eval" / f"{s}_hard.csv")] for s in summary}
    assert seeds["default"] == seeds["manual"] == seeds["bo"]
    assert len(seeds["bo"]) == CFG.eval.test_episodes
    report = (out / "report.md").read_text()
    for needle in ("Table I", "Table II", "PPO-Default", "BO"):
        assert needle in report
    for png in (out / "figures").glob("*.png"):
        assert png.read_bytes()[:4] == b"\x89PNG"
    assert len(list((out / "figures").glob("*.png"))) >= 5


def test_resume_reused_finished_work_and_ran_no_trial_twice(study_dir):
    out, before = study_dir
    for p, mtime in before.items():
        assert os.path.getmtime(out / p / "summary.json") == mtime
    with sqlite3.connect(out / "search" / "journal.sqlite") as conn:
        rows = conn.execute("SELECT status FROM trials").fetchall()
    n = CFG.search.n_warmup + CFG.search.n_trials
    assert [r[0] for r in rows] == ["done"] * n
    # Each trial trained once: one run directory each, each finished exactly once.
    for trial in sorted((out / "search" / "trials").iterdir()):
        assert json.loads((trial / "summary.json").read_text())["resumed"] in (0, 1)


def test_rerun_of_a_finished_study_reuses_everything(study_dir, capsys):
    out, _ = study_dir
    stamp = os.path.getmtime(out / "eval" / "summary.json")
    study = Study(CFG, out, progress=True)
    study.open()
    study.baselines()
    study.search()
    study.evaluate()
    said = capsys.readouterr().out
    assert said.count("done before, reused") == 3
    assert os.path.getmtime(out / "eval" / "summary.json") == stamp


def test_another_config_is_refused(study_dir):
    out, _ = study_dir
    other = CFG.replace(train={"seed": 5})
    with pytest.raises(ResumeError, match="another configuration"):
        Study(other, out).open()
