"""``bocurriculum new-family NAME``: the skeleton it writes is a family whose smoke study runs
as written (the budget trained in full, the curricula switching stages); it refuses to
overwrite a file unless told, and a name that breaks the rule."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from bocurriculum.cli import main
from bocurriculum.config import tomllib
from bocurriculum.families import get_family
from bocurriculum.families.template import NAME_RULE, class_name, render, template_text

ROOT = Path(__file__).resolve().parents[2]


def _rows(path: Path) -> list[dict]:
    with path.open() as f:
        return list(csv.DictReader(f))


@pytest.mark.slow
def test_the_skeleton_runs_its_smoke_study_as_written(tmp_path, capsys):
    path = tmp_path / "reach_family.py"
    assert main(["new-family", "reach", "--out", str(path)]) == 0
    assert f"--family {path}:FAMILY --preset smoke" in capsys.readouterr().out
    out = tmp_path / "study"
    proc = subprocess.run(
        [sys.executable, "-m", "bocurriculum", "run", "--family", f"{path}:FAMILY", "--preset",
         "smoke", "--out", str(out), "--quiet"],
        cwd=tmp_path, capture_output=True, text=True, check=False, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = (out / "report.md").read_text()
    assert "env family: reach" in report and "parameters ψ = [distance, noise]" in report
    runs = sorted(out.glob("runs/*/seed_*"))
    schemes = {r.parent.name for r in runs}
    assert schemes == {"default", "manual", "bo"}
    sequences: dict[str, set] = {s: set() for s in schemes}
    for run in runs:
        summary = json.loads((run / "summary.json").read_text())
        study = json.loads((run / "config.json").read_text())["study"]
        nominal = study["train"]["episodes"]
        assert nominal >= 12, nominal  # the smoke preset's budget, not cut by the family
        assert summary["episodes"] >= nominal, (run, summary["episodes"], nominal)
        env = study["env"]
        assert summary["timesteps"] >= nominal * env["max_steps"] // env["frame_skip"]
        rows = _rows(run / "episodes.csv")
        assert len(rows) == summary["episodes"]
        stages = {r["stage"] for r in rows}
        if run.parent.name == "default":
            assert stages == {"0"}, stages
        else:  # a curriculum: its episodes switched stages
            assert len(stages) >= 2, (run, stages)
        assert all(r["reached"] in ("True", "False") for r in rows)  # the declared metric
        sequences[run.parent.name].add(tuple((r["distance"], r["noise"]) for r in rows))
    assert len({seq for seqs in sequences.values() for seq in seqs}) == len(schemes)
    evals = json.loads((out / "eval" / "summary.json").read_text())
    assert set(evals) == schemes
    assert all("success_rate" in by_seed[seed]["hard"]
               for by_seed in evals.values() for seed in by_seed)


def test_the_skeleton_is_a_valid_family_named_as_asked(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["new-family", "my_env"]) == 0  # default: ./NAME_family.py
    path = tmp_path / "my_env_family.py"
    text = path.read_text()
    assert "$" not in text and "# CHANGE:" in text
    assert text == render("my_env", "my_env_family.py")
    family = get_family(f"{path}:FAMILY")
    assert family.name == "my_env" and family.param_names == ("distance", "noise")
    assert {"smoke", "quick"} <= set(family.presets)
    setting = family.setting(family.default_setting)
    family.probe(setting.stages, {"max_steps": 20, "frame_skip": 1})
    env = family.make(None, {"max_steps": 7, "frame_skip": 2})  # max_steps honoured
    env.reset(seed=0, options=setting.stages[-1])
    steps, done = 0, False
    while not done:
        _, _, terminated, truncated, info = env.step(env.action_space.sample())
        steps, done = steps + 1, terminated or truncated
    assert steps == 4 and set(family.episode_metrics(info)) == {"reached", "final_gap"}
    assert class_name("my_env") == "MyEnv" and class_name("reach") == "ReachEnv"


def test_an_existing_file_is_refused_unless_forced(tmp_path, capsys):
    path = tmp_path / "mine.py"
    path.write_text("# my edits\n")
    assert main(["new-family", "mine", "--out", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "already exists" in err and "--force" in err
    assert path.read_text() == "# my edits\n"
    assert main(["new-family", "mine", "--out", str(path), "--force"]) == 0
    assert "class MineEnv(gym.Env)" in path.read_text()
    # a directory gets NAME_family.py inside it, refused the same way the second time
    assert main(["new-family", "mine", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "mine_family.py").is_file()
    assert main(["new-family", "mine", "--out", str(tmp_path)]) == 2


@pytest.mark.parametrize("name", ["9lives", "my-env", "my env", "_x", "é", "a" * 41])
def test_a_bad_name_is_refused_naming_the_rule_and_the_value(tmp_path, monkeypatch, capsys,
                                                             name):
    monkeypatch.chdir(tmp_path)
    assert main(["new-family", name]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and NAME_RULE in err and repr(name) in err
    assert not list(tmp_path.iterdir())


def test_out_must_be_a_python_file(tmp_path, capsys):
    assert main(["new-family", "mine", "--out", str(tmp_path / "mine.txt")]) == 2
    assert ".py file" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def test_the_template_ships_as_package_data():
    import fnmatch

    data = tomllib.loads((ROOT / "pyproject.toml").read_text())
    globs = data["tool"]["setuptools"]["package-data"]["bocurriculum"]
    assert any(fnmatch.fnmatch("families/template.py.txt", g) for g in globs), globs
    assert "FAMILY = EnvFamily(" in template_text()


def test_new_family_has_help(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["new-family", "--help"])
    assert exit_.value.code == 0
    assert "# CHANGE:" in capsys.readouterr().out
