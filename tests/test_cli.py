import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from bocurriculum.cli import build_parser, main
from bocurriculum.errors import ConfigError

COMMANDS = ["run", "train", "evaluate", "search", "report", "presets", "tracks"]


@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_has_help(command, capsys):
    with pytest.raises(SystemExit) as exit_:
        build_parser().parse_args([command, "--help"])
    assert exit_.value.code == 0
    assert len(capsys.readouterr().out) > 200


def test_presets_show_prints_the_preset(capsys):
    assert main(["presets", "show", "quick"]) == 0
    assert "[train]" in capsys.readouterr().out


def test_bad_config_fails_fast_before_any_work(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[train]\nepisodes = -3\n")
    out = tmp_path / "study"
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "bocurriculum.cli", "run", "--preset", "smoke", "--config", str(bad),
         "--out", str(out)], capture_output=True, text=True, check=False)
    assert proc.returncode == 2
    assert "train.episodes must be >= 2; got -3" in proc.stderr
    assert not out.exists() and time.perf_counter() - t0 < 30


def test_tracks_command_writes_a_png(tmp_path):
    out = tmp_path / "tracks.png"
    assert main(["tracks", "--turn-rate", "0.31", "0.71", "--obstacle-prob", "0.05", "0.13",
                 "--seeds", "0", "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_report_on_a_non_study_dir(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "neither a study directory (no study.json) nor a training run" in err


def test_report_on_a_training_run_plots_its_curves(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["train", "--preset", "smoke", "--out", str(run), "--quiet"]) == 0
    capsys.readouterr()
    assert main(["report", str(run)]) == 0
    out = capsys.readouterr().out
    for name in ("training", "validation"):
        png = run / "figures" / f"{name}.png"
        assert f"figures/{name}.png: {png}" in out
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_train_trains_any_fixed_scheme_as_the_study_does(tmp_path):
    """``train --scheme hard`` writes the hard-only curriculum that the study trains."""
    import json

    from bocurriculum.config import load_config
    from bocurriculum.study.schemes import scheme_curriculum

    run = tmp_path / "hard"
    assert main(["train", "--preset", "smoke", "--scheme", "hard", "--out", str(run),
                 "--quiet"]) == 0
    expected, _ = scheme_curriculum(load_config("smoke"), "hard")
    assert json.loads((run / "curriculum.json").read_text()) == expected.to_dict()


def test_train_refuses_changepoints_for_a_scheme_with_its_own(tmp_path, capsys):
    assert main(["train", "--preset", "smoke", "--scheme", "manual", "--changepoints", "3",
                 "--out", str(tmp_path / "r")]) == 2
    assert "--changepoints is for --scheme curriculum" in capsys.readouterr().err


def test_set_overrides_config_fields_after_the_config_file_and_validates_them(tmp_path):
    from bocurriculum.cli import _load, build_parser

    cfg_file = tmp_path / "c.toml"
    cfg_file.write_text("[train]\nepisodes = 30\n")
    args = build_parser().parse_args([
        "run", "--preset", "smoke", "--config", str(cfg_file), "--set", "train.episodes=40",
        "--set", "search.executor=ray", "--set", 'study.schemes=["default", "hard"]',
        "--set", "setting=turn_rate"])
    cfg = _load(args)
    assert (cfg.train.episodes, cfg.search.executor, cfg.setting) == (40, "ray", "turn_rate")
    assert cfg.study.schemes == ("default", "hard")
    for bad, match in (("train.episodez=3", "unknown config key train.'episodez'"),
                       ("train.episodes=x", "train.episodes must be an integer; got 'x'"),
                       ("episodes", "--set expects SECTION.KEY=VALUE")):
        with pytest.raises(ConfigError, match=re.escape(match)):
            _load(build_parser().parse_args(["run", "--preset", "smoke", "--set", bad]))


def test_version_is_written_once_and_reported_by_the_cli(capsys):
    from importlib import metadata

    import bocurriculum

    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0
    assert capsys.readouterr().out == f"bocurriculum {bocurriculum.__version__}\n"
    assert metadata.version("bocurriculum") == bocurriculum.__version__
    pyproject = (Path(__file__).parents[1] / "pyproject.toml").read_text()
    assert not re.search(r"^version\s*=\s*\"", pyproject, re.MULTILINE)  # dynamic


def test_the_help_of_run_and_tracks_says_what_they_do(capsys):
    for command, said in (("run", "Train the study's schemes (study.schemes or --schemes"),
                          ("tracks", "Render full-map images of CarRacing tracks")):
        with pytest.raises(SystemExit):
            build_parser().parse_args([command, "--help"])
        text = " ".join(capsys.readouterr().out.split())
        assert said in text, text
        assert "all three" not in text


def test_an_unexpected_error_asks_for_a_report_naming_the_version(monkeypatch, capsys):
    import platform

    import bocurriculum
    from bocurriculum import cli

    def broken(args):
        raise RuntimeError("a bug")

    monkeypatch.setattr(cli, "cmd_presets", broken)
    assert cli.main(["presets", "list"]) == 1
    err = capsys.readouterr().err
    assert "RuntimeError: a bug" in err  # the traceback
    assert (f"this line: bocurriculum {bocurriculum.__version__}, Python "
            f"{platform.python_version()}") in err


@pytest.mark.parametrize("command, said", [
    ("train", "the setting's first stage throughout"),
    ("evaluate", "print the return and the env family's metrics"),
])
def test_the_help_of_train_and_evaluate_speaks_of_any_family(command, said, capsys):
    """CarRacing's numbers and its paper are not every family's defaults."""
    with pytest.raises(SystemExit):
        build_parser().parse_args([command, "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert said in text, text
    for carracing in ("0.31", "0.05", "paper's metrics", "authors'"):
        assert carracing not in text, carracing
