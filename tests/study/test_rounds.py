"""The final comparison in rounds (study.max_seeds): the seeds it reserves, when it adds a
round and when it stops, and a smoke study killed in its second round and resumed gives the
uninterrupted study's answer."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from bocurriculum.config import load_config
from bocurriculum.errors import ConfigError
from bocurriculum.study.pipeline import Study, run_study

pytestmark = pytest.mark.slow  # full studies: make test runs them, make test-fast leaves them out

ROUNDS = {"study": {"schemes": ["default", "manual"], "max_seeds": 4}}


def test_rounds_reserve_seeds_and_are_validated():
    cfg = load_config("smoke", overrides={"study": {**ROUNDS["study"], "max_seeds": 6}})
    plan = cfg.seed_plan()
    assert cfg.final_rounds() == (2, 4, 6)
    assert plan.final == (3, 4) and plan.reserve == (3, 4, 5, 6, 7, 8)
    assert load_config("smoke").final_rounds() == (2,)
    assert load_config("smoke").seed_plan().reserve == (3, 4)
    with pytest.raises(ConfigError, match=r"study.max_seeds \(1\) must be 0 or at least eval.seeds"):
        load_config("smoke", overrides={"study": {"max_seeds": 1}})
    with pytest.raises(ConfigError, match="study.max_seeds must be an integer >= 0"):
        load_config("smoke", overrides={"study": {"max_seeds": -3}})
    with pytest.raises(ConfigError, match="study.spending must be one of"):
        load_config("smoke", overrides={"study": {"spending": "linear"}})
    with pytest.raises(ConfigError, match=r"\(study.max_seeds = 120\) reach"):
        load_config("smoke", overrides={"study": {"max_seeds": 120}})


def _summary(tmp_path, a, b):
    (tmp_path / "eval").mkdir(parents=True, exist_ok=True)
    summary = {"default": {str(s): {"hard": {"return_mean": v}} for s, v in a.items()},
               "manual": {str(s): {"hard": {"return_mean": v}} for s, v in b.items()}}
    (tmp_path / "eval" / "summary.json").write_text(json.dumps(summary))


def test_a_round_is_added_until_the_primary_comparison_is_resolved(tmp_path):
    cfg = load_config("smoke", overrides={"study": {"schemes": ["default", "manual"],
                                                    "max_seeds": 16, "spending": "pocock"},
                                          "eval": {"seeds": 4}})
    study = Study(cfg, tmp_path)
    assert cfg.final_rounds() == (4, 8, 16) and study.final_seeds == (3, 4, 5, 6)
    reserve = cfg.seed_plan().reserve
    _summary(tmp_path, {s: 10.0 + s for s in reserve[:4]}, dict.fromkeys(reserve[:4], 0.0))
    # 4 of 4 seeds won: the first look may reject nothing (Pocock's boundaries at 4, 8, 16
    # seeds: none, all 8 won, at most 3 of 16 lost)
    assert study.next_round() == reserve[:8]
    study.final_seeds = reserve[:8]
    _summary(tmp_path, {s: 10.0 + s for s in reserve[:8]}, dict.fromkeys(reserve[:8], 0.0))
    assert study.next_round() is None  # 8 of 8: resolved at the second look
    _summary(tmp_path, {s: 10.0 + s for s in reserve[:8]},
             {s: 0.0 if s != reserve[0] else 99.0 for s in reserve[:8]})
    assert study.next_round() == reserve  # 7 of 8 is not enough: the cap round
    # a round not fully tested yet adds nothing (the step itself finishes it)
    _summary(tmp_path, {s: 1.0 for s in reserve[:6]}, dict.fromkeys(reserve[:6], 0.0))
    assert study.next_round() is None
    # one round only: never a next one
    single = Study(load_config("smoke"), tmp_path / "single")
    assert single.next_round() is None


def _kill_in_round_two(out):
    code = ("from bocurriculum.config import load_config; "
            "from bocurriculum.study.pipeline import run_study; "
            f"run_study(load_config('smoke', overrides={ROUNDS!r}), {str(out)!r}, progress=False)")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    marker = out / "runs" / "default" / "seed_05" / "summary.json"  # round 2's first run
    deadline = time.time() + 300
    while time.time() < deadline and not marker.exists():
        assert proc.poll() is None, "the study stopped before its second round"
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    time.sleep(1.0)
    assert not (out / "runs" / "manual" / "seed_06" / "summary.json").exists()  # round 2 cut


def test_a_study_killed_in_its_second_round_resumes_to_the_same_answer(tmp_path):
    cfg = load_config("smoke", overrides=ROUNDS)
    straight, killed = tmp_path / "straight", tmp_path / "killed"
    run_study(cfg, straight, progress=False)
    _kill_in_round_two(killed)
    run_study(cfg, killed, progress=False)
    for study in (straight, killed):
        summary = json.loads((study / "eval" / "summary.json").read_text())
        assert sorted(summary["default"]) == [f"{s}" for s in range(3, 7)]  # the cap: 4 seeds
    assert json.loads((straight / "eval" / "summary.json").read_text()) == json.loads(
        (killed / "eval" / "summary.json").read_text())
    meta = json.loads((killed / "study.json").read_text())
    assert meta["rounds"] == [2, 4]
    assert any(k.startswith("baselines (round 2") for k in meta["timings"])
    md = (killed / "report.md").read_text()
    section = md[md.index("| Round | Paired seeds |"):]
    assert section.count("| continue |") == 1 and "| not resolved |" in section
    assert "stopped: the cap of 4 seeds was reached, not resolved" in md
    straight_md = (straight / "report.md").read_text()
    assert straight_md[straight_md.index("| Round |"):straight_md.index("*Run scores")] == \
        md[md.index("| Round |"):md.index("*Run scores")]
    assert os.path.exists(killed / "runs" / "manual" / "seed_06" / "summary.json")
