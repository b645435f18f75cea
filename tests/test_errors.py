"""Clean failures: every user-facing error exits 2 with one ``error:`` line that names the
file, key or value and says what to do; no traceback unless ``--debug``; a failing rerun
leaves finished results byte for byte as they were; damaged pieces that are safe to redo are
redone.

The commands run as real subprocesses on one tiny model trained once for the module.
"""

from __future__ import annotations

import json
import os
import shutil
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from bocurriculum import cli
from bocurriculum.errors import ModelError, ResumeError


def bocurriculum(*args: str, cwd: Path | None = None, code: str | None = None,
                 timeout: float = 90) -> subprocess.CompletedProcess:
    """The CLI as a user runs it (``code``: Python run before ``main``, e.g. to hide ray)."""
    if code is None:
        cmd = [sys.executable, "-m", "bocurriculum.cli", *args]
    else:
        cmd = [sys.executable, "-c",
               f"import sys; {code}; from bocurriculum.cli import main; sys.exit(main())", *args]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=cwd, timeout=timeout,
                          check=False)


def assert_one_line_error(proc: subprocess.CompletedProcess, *names: str) -> str:
    """Exit 2, exactly one stderr line, starting with ``error:`` and naming ``names``."""
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    assert "Traceback" not in proc.stderr
    for name in names:
        assert name in lines[0], (name, lines[0])
    return lines[0]


def snapshot(root: Path) -> dict[str, tuple[bytes, int]]:
    """Bytes and mtime of every file under ``root``."""
    return {str(p.relative_to(root)): (p.read_bytes(), p.stat().st_mtime_ns)
            for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    """One finished smoke training run, shared by the module (copy it before damaging it)."""
    out = tmp_path_factory.mktemp("trained") / "run"
    proc = bocurriculum("train", "--preset", "smoke", "--out", str(out), "--quiet",
                        timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert (out / "summary.json").exists()
    return out


@pytest.fixture
def run_copy(trained, tmp_path) -> Path:
    dst = tmp_path / "run"
    shutil.copytree(trained, dst)
    return dst


# ----------------------------------------------------------------------------- models


@pytest.mark.parametrize("damage", ["random bytes", "cut in half", "empty"])
def test_evaluating_a_damaged_model_file_is_one_line(trained, tmp_path, damage):
    good = (trained / "model_best.zip").read_bytes()
    data = {"random bytes": os.urandom(3000), "cut in half": good[: len(good) // 2],
            "empty": b""}[damage]
    bad = tmp_path / "BAD.zip"
    bad.write_bytes(data)
    line = assert_one_line_error(
        bocurriculum("evaluate", str(bad), "--preset", "smoke", "--episodes", "1", "--quiet"),
        str(bad))
    assert "retrain it or point to another model file" in line
    assert bad.read_bytes() == data


def test_debug_shows_the_traceback(tmp_path):
    bad = tmp_path / "BAD.zip"
    bad.write_bytes(b"PK\x03\x04 not really a zip")
    for args in (["--debug", "evaluate", str(bad)], ["evaluate", str(bad), "--debug"]):
        proc = bocurriculum(*args, "--preset", "smoke", "--quiet")
        assert proc.returncode == 2
        assert "Traceback" in proc.stderr and "ModelError" in proc.stderr
        assert proc.stderr.strip().splitlines()[-1].startswith(f"error: {bad}")


def test_a_state_model_with_pixel_settings_is_refused_before_any_episode(trained, tmp_path):
    lone = tmp_path / "lone"  # no config.json beside it: the env comes from --preset
    lone.mkdir()
    shutil.copy(trained / "model_best.zip", lone / "model.zip")
    out = tmp_path / "eval"
    line = assert_one_line_error(
        bocurriculum("evaluate", str(lone / "model.zip"), "--preset", "paper", "--episodes", "1",
                     "--quiet", "--out", str(out)),
        str(lone / "model.zip"), "state-vector", "pixel", "--preset paper")
    assert "trained with" in line
    assert not out.exists()


def test_observation_space_check_both_ways():
    from gymnasium.spaces import Box

    from bocurriculum.training.policy import check_observation_space

    class Model:
        def __init__(self, shape):
            self.observation_space = Box(0, 1, shape)

    pixels, state = Box(0, 255, (96, 96, 3)), Box(-1, 1, (28,))
    with pytest.raises(ModelError, match=r"pixel observations \(3x96x96.*state-vector"):
        check_observation_space(Model((3, 96, 96)), state, "cnn.zip")
    with pytest.raises(ModelError, match=r"cnn.zip was trained on state-vector.*gives pixel"):
        check_observation_space(Model((28,)), pixels, "cnn.zip")
    check_observation_space(Model((3, 96, 96)), pixels)  # SB3 stores images channel-first
    check_observation_space(Model((28,)), state)


# ----------------------------------------------------------------------------- outputs


def test_train_out_that_is_a_file(tmp_path):
    target = tmp_path / "results.txt"
    target.write_text("precious")
    line = assert_one_line_error(
        bocurriculum("train", "--preset", "smoke", "--out", str(target), "--quiet"), str(target))
    assert "not a directory" in line
    assert target.read_text() == "precious"
    nested = target / "run"  # a file where a parent directory should be
    assert_one_line_error(bocurriculum("run", "--preset", "smoke", "--out", str(nested),
                                       "--quiet"), str(nested), str(target))


def test_read_only_out_directory(tmp_path, monkeypatch, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        if not os.access(ro, os.W_OK):  # not root: the real thing, as a subprocess
            assert_one_line_error(bocurriculum("train", "--preset", "smoke", "--out",
                                               str(ro / "run"), "--quiet"), str(ro), "writable")
        # root writes anywhere: check the same path in process with access denied
        real = os.access
        monkeypatch.setattr(os, "access", lambda p, mode: False if Path(p) == ro else
                            real(p, mode))
        for args in (["train", "--out", str(ro)], ["search", "--out", str(ro / "s")]):
            assert cli.main([*args, "--preset", "smoke", "--quiet"]) == 2
            err = capsys.readouterr().err.strip().splitlines()
            assert len(err) == 1 and err[0].startswith("error: ") and "not writable" in err[0]
        assert list(ro.iterdir()) == []
    finally:
        ro.chmod(0o755)


# ----------------------------------------------------------------------------- journals


def _journal_with_a_trial(path: Path) -> None:
    from bocurriculum.search.journal import Journal

    with Journal(path) as j:
        for i in range(30):  # enough rows for the trials table to span several pages
            t = j.add_trial("warmup", [i, i + 1, i + 2], seeds=[0])
            j.mark_running(t, 0)
            j.mark_done(t, 0, 1.0, {"curve": list(range(200))})


@pytest.mark.parametrize("kind", ["not sqlite", "another program's sqlite", "damaged pages"])
def test_resuming_a_search_with_a_bad_journal(tmp_path, kind):
    study = tmp_path / "study"
    path = study / "search" / "journal.sqlite"
    path.parent.mkdir(parents=True)
    if kind == "not sqlite":
        path.write_bytes(b"these are not the trials you are looking for\n" * 100)
    elif kind == "another program's sqlite":
        with sqlite3.connect(path) as conn:
            conn.execute("CREATE TABLE songs (title TEXT)")
            conn.execute("INSERT INTO songs VALUES ('la')")
        conn.close()
    else:
        _journal_with_a_trial(path)
        data = bytearray(path.read_bytes())
        assert len(data) > 3 * 4096
        data[2 * 4096 + 8: 2 * 4096 + 600] = b"\xff" * 592  # page 3: fine header, bad tree
        path.write_bytes(bytes(data))
    before = snapshot(study)
    line = assert_one_line_error(
        bocurriculum("search", "--preset", "smoke", "--out", str(study), "--quiet"), str(path))
    assert "move it away or use a new output directory" in line
    if kind == "another program's sqlite":
        assert "another program" in line
    assert snapshot(study) == before  # refused untouched: no WAL switch, no tables added


def test_journal_refuses_damage_found_only_by_a_later_query(tmp_path):
    from bocurriculum.search.journal import Journal

    path = tmp_path / "j.sqlite"
    _journal_with_a_trial(path)
    data = bytearray(path.read_bytes())
    data[-4096 + 8:] = b"\x00\x07" * ((4096 - 8) // 2)
    path.write_bytes(bytes(data))
    with pytest.raises(ResumeError, match="not a readable search journal"):
        Journal(path)


# ----------------------------------------------------------------------------- run files


@pytest.mark.parametrize("name", ["summary.json", "config.json"])
def test_a_cut_off_json_of_a_finished_run_fails_and_touches_nothing(run_copy, name):
    path = run_copy / name
    path.write_bytes(path.read_bytes()[:40])
    before = snapshot(run_copy)
    line = assert_one_line_error(
        bocurriculum("train", "--preset", "smoke", "--out", str(run_copy), "--quiet"), str(path))
    assert "restore it, or delete" in line
    assert snapshot(run_copy) == before


@pytest.mark.slow
def test_a_failing_rerun_leaves_a_finished_run_untouched(run_copy):
    before = snapshot(run_copy)
    line = assert_one_line_error(
        bocurriculum("train", "--preset", "smoke", "--seed", "1", "--out", str(run_copy),
                     "--quiet"), str(run_copy))
    assert "different configuration" in line and "seed" in line
    assert snapshot(run_copy) == before
    proc = bocurriculum("train", "--preset", "smoke", "--out", str(run_copy), "--quiet")
    assert proc.returncode == 0, proc.stderr  # finished: nothing to do, nothing rewritten
    assert snapshot(run_copy) == before


def test_a_garbled_log_of_an_unfinished_run_fails_before_any_work(run_copy):
    (run_copy / "summary.json").unlink()  # unfinished, with a checkpoint after some episodes
    state = json.loads((run_copy / "checkpoint" / "state.json").read_text())
    assert state["episodes_logged"] > 0
    log = run_copy / "episodes.csv"
    log.write_bytes(b"\x00\xff\xfe garbage \x00" * 50)
    before = snapshot(run_copy)
    line = assert_one_line_error(
        bocurriculum("train", "--preset", "smoke", "--out", str(run_copy), "--quiet"), str(log))
    assert "checkpoint" in line
    assert snapshot(run_copy) == before


def test_cut_off_logs_and_checkpoints_are_recovered(run_copy, capsys):
    from bocurriculum.config import load_config
    from bocurriculum.study.pipeline import default_curriculum
    from bocurriculum.training.run import EPISODE_FIELDS, _Run, _truncate_csv, check_run_dir

    cfg = load_config("smoke")
    log = run_copy / "episodes.csv"
    lines = log.read_text().splitlines(keepends=True)
    log.write_text("".join(lines[:4]) + lines[4][:10])  # killed mid-row
    _truncate_csv(log, EPISODE_FIELDS, keep=10)
    assert log.read_text().splitlines() == [v.rstrip("\r\n") for v in lines[:4]]
    log.write_text(lines[0][:7])  # killed inside the header
    _truncate_csv(log, EPISODE_FIELDS, keep=10)
    assert log.read_text().splitlines() == [lines[0].rstrip("\r\n")]
    log.write_bytes(b"\xff\xfe")  # garbage, but no row of it is needed
    _truncate_csv(log, EPISODE_FIELDS, keep=0)
    with pytest.raises(ResumeError, match="episodes.csv"):
        log.write_bytes(b"\xff\xfe")
        _truncate_csv(log, EPISODE_FIELDS, keep=3)

    (run_copy / "summary.json").unlink()
    state = run_copy / "checkpoint" / "state.json"
    state.write_text(state.read_text()[:50])  # a cut-off checkpoint: restart from scratch
    check_run_dir(run_copy)
    run = _Run(cfg, default_curriculum(cfg), run_copy, "default", progress=False)
    assert run.restore() is False and run.episodes_logged == 0
    assert "restarting the unfinished run" in capsys.readouterr().err


def test_a_cut_off_study_file_fails_before_any_work(tmp_path):
    study = tmp_path / "study"
    (study / "eval").mkdir(parents=True)
    (study / "study.json").write_text(json.dumps({"config": {}, "setting": "both",
                                                  "timings": {}}))
    summary = study / "eval" / "summary.json"
    summary.write_text('{"default": {"0": {"hard": {"return_me')
    before = snapshot(study)
    line = assert_one_line_error(
        bocurriculum("run", "--preset", "smoke", "--out", str(study), "--quiet"), str(summary))
    assert "move it away and rerun" in line
    assert snapshot(study) == before


def test_report_reads_around_damaged_run_files(run_copy):
    from bocurriculum.report.study import load_run

    (run_copy / "summary.json").write_text('{"run_dir": ')
    (run_copy / "curriculum.json").write_text("{")
    (run_copy / "evaluations.csv").write_bytes(b"\x00\xff" * 10)
    notes: list[str] = []
    data = load_run(run_copy, notes)
    assert not data.finished and data.curriculum is None and data.evaluations == {}
    assert len(data.episodes["return"]) > 0
    assert len(notes) == 3 and all("could not be read" in n for n in notes)


# ----------------------------------------------------------------------------- ray


def test_ray_executor_without_ray_names_the_install_command(tmp_path):
    out = tmp_path / "s"
    line = assert_one_line_error(
        bocurriculum("search", "--preset", "smoke", "--executor", "ray", "--out", str(out),
                     "--quiet", code="sys.modules['ray'] = None"),
        'pip install -e ".[ray]"')
    assert "--executor local" in line
    assert not out.exists()


def test_a_ray_address_that_does_not_answer_fails_fast(tmp_path):
    pytest.importorskip("ray")
    out = tmp_path / "s"
    t0 = time.perf_counter()
    assert_one_line_error(
        bocurriculum("search", "--preset", "smoke", "--executor", "ray", "--ray-address",
                     "127.0.0.1:1", "--out", str(out), "--quiet"), "127.0.0.1:1", "ray start")
    assert time.perf_counter() - t0 < 30
    assert not out.exists()


# ----------------------------------------------------------------------------- bugs


def test_an_unexpected_error_shows_its_traceback_and_asks_for_a_report(monkeypatch, capsys):
    def boom(args):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(cli, "cmd_presets", boom)
    assert cli.main(["presets", "list"]) == 1
    err = capsys.readouterr().err
    assert "Traceback" in err and "ZeroDivisionError: a bug" in err
    assert err.strip().splitlines()[-1].startswith("error: unexpected error")
    assert "report" in err.strip().splitlines()[-1]
    with pytest.raises(ZeroDivisionError):
        cli.main(["--debug", "presets", "list"])
