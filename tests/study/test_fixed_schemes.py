"""Studies without a search: fixed schemes only, compared with a reference scheme."""

import json

import pytest

from bocurriculum.cli import main
from bocurriculum.config import load_config
from bocurriculum.study import run_study

pytestmark = pytest.mark.slow  # full studies: make test runs them, make test-fast leaves them out


def test_a_study_without_bo_trains_the_fixed_schemes_and_compares_them_with_the_reference(
        tmp_path):
    cfg = load_config("smoke", overrides={
        "study": {"schemes": ["default", "hard", "reverse", "paper-bo"]}})
    report = run_study(cfg, tmp_path, progress=False).read_text()
    assert not (tmp_path / "search").exists()  # no search ran
    assert {d.name for d in (tmp_path / "runs").iterdir()} == {"default", "hard", "reverse",
                                                              "paper-bo"}
    meta = json.loads((tmp_path / "study.json").read_text())
    assert meta["reference"] == "default" and meta["fingerprint"]["numerics"] == "portable"
    paper = json.loads((tmp_path / "runs" / "paper-bo" / "seed_03" / "summary.json")
                       .read_text())["curriculum"]
    # the paper's BO changepoints (161, 418, 737 of 1000) scaled to the smoke budget of 12
    assert [s["start"] for s in paper["stages"]] == [0, 2, 5, 9]
    # the primary comparison (the reference against the first other scheme) and the others,
    # Holm-adjusted, each a row of the paired table
    rows = [line for line in report.splitlines() if line.startswith("| PPO-Default − ")]
    assert [r.split(" | ")[1] for r in rows] == ["primary", "Holm-adjusted over 2",
                                                  "Holm-adjusted over 2"]
    for label in ("Hard only", "Reversed curriculum", "Paper's BO curriculum"):
        assert any(r.startswith(f"| PPO-Default − {label} |") for r in rows), label
    assert "**Primary comparison**, PPO-Default − Paper's BO curriculum" in report
    assert "P(first beats second on a seed)" in report
    assert "search: none (fixed schemes only)" in report and "search planned" not in report
    for absent in ("no bo training runs", "no BO search journal", "video skipped",
                   "GP posterior figure skipped", "no manual training runs"):
        assert absent not in report  # nothing of a search or of an unlisted scheme is missing


def test_the_gate_presets_dry_run_prints_its_plan_and_trains_nothing(tmp_path, capsys):
    out = tmp_path / "gate"
    assert main(["run", "--preset", "gate", "--out", str(out), "--dry-run"]) == 0
    said = capsys.readouterr().out
    assert "250,000 timesteps (~1000 nominal episodes of 250 steps, the env keeps its own time " \
        "limit; curricula count episodes)" in said and "10 seeds each" in said
    assert "dry run: nothing was trained or written" in said and not out.exists()


def test_every_test_records_its_fingerprint_and_a_mixed_one_is_refused(tmp_path):
    import pytest

    from bocurriculum.errors import ResumeError

    cfg = load_config("smoke", overrides={"study": {"schemes": ["default"]}})
    run_study(cfg, tmp_path, progress=False)
    prints = json.loads((tmp_path / "eval" / "fingerprints.json").read_text())
    study_fp = json.loads((tmp_path / "study.json").read_text())["fingerprint"]
    seeds = sorted(prints["default"])
    assert len(seeds) == len(cfg.seed_plan().final)
    assert all(prints["default"][s]["numerics"] == study_fp["numerics"] == "portable"
               for s in seeds)
    # one agent's test is to be redone; another's was computed under another fingerprint
    summary_path = tmp_path / "eval" / "summary.json"
    summary = json.loads(summary_path.read_text())
    del summary["default"][seeds[1]]
    summary_path.write_text(json.dumps(summary))
    prints["default"][seeds[0]] = {**prints["default"][seeds[0]], "torch": "0.0.0"}
    (tmp_path / "eval" / "fingerprints.json").write_text(json.dumps(prints))
    with pytest.raises(ResumeError, match=f"the test of default seed {seeds[1]} was computed "
                                          "under another numerics fingerprint"):
        run_study(cfg, tmp_path, progress=False)
