"""`bocurriculum status DIR`: read a study's files and journal, change nothing."""

import hashlib
import json

import pytest

from bocurriculum.cli import main
from bocurriculum.config import load_config
from bocurriculum.errors import BocurriculumError
from bocurriculum.search.journal import Journal
from bocurriculum.study.status import format_status, study_status


def _digest(root):
    """Every file's digest; SQLite's own -shm/-wal files of a WAL journal, which any reader
    may create and remove, are not the study's content."""
    return {p.relative_to(root): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*"))
            if p.is_file() and not p.name.endswith(("-shm", "-wal"))}


def test_status_counts_runs_reads_the_journal_and_changes_nothing(tmp_path, capsys):
    from bocurriculum.study import Study

    cfg = load_config("smoke", overrides={"study": {"schemes": ["default", "manual", "bo"]},
                                          "search": {"parallel": 2}})
    Study(cfg, tmp_path, progress=False).open()
    final = cfg.seed_plan().final
    done = tmp_path / "runs" / "default" / f"seed_{final[0]:02d}"
    done.mkdir(parents=True)
    (done / "summary.json").write_text(json.dumps({  # read as a TrainResult
        "run_dir": str(done), "scheme": "default", "curriculum": {}, "learning_rate": 3e-4,
        "seed": final[0], "timesteps": 600, "episodes": cfg.train.episodes,
        "wall_seconds": 30.0, "final_model": "", "best_model": "", "best_validation": 1.0,
        "evaluations": [], "switches": [], "resumed": 0, "fingerprint": {},
        "forked_episodes": 0}))
    half = tmp_path / "runs" / "manual" / f"seed_{final[0]:02d}"
    half.mkdir(parents=True)
    (half / "episodes.csv").write_text("episode\n" + "".join(f"{i}\n" for i in range(6)))
    with Journal(tmp_path / "search" / "journal.sqlite") as j:
        a = j.add_trial("warmup", [3, 6, 9], [0, 1])
        j.add_trial("bo", [4, 7, 10], [0, 1])
        for seed, value in ((0, 10.0), (1, 14.0)):
            j.mark_running(a, seed)
            j.mark_done(a, seed, value, {}, {})
    before = _digest(tmp_path)
    st = study_status(tmp_path)
    assert _digest(tmp_path) == before  # nothing written, the journal included
    assert st.final["default"] == {"done": 1, "running": 0, "left": len(final) - 1}
    assert st.final["manual"] == {"done": 0, "running": 1, "left": len(final) - 1}
    assert st.final["bo"]["left"] == len(final)
    assert st.search == {"warmup": {"done": 1}, "bo": {"pending": 1}}
    assert st.best["point"] == [3, 6, 9] and st.best["mean"] == pytest.approx(12.0)
    # runs left: 2 x final - 1 (default) + 1 - 6/12 (manual, half done) + 2 pending BO runs
    assert st.runs_left == pytest.approx(3 * len(final) - 1 - 0.5 + 2)
    assert len(st.run_seconds) == 3 and st.run_seconds[0] == 30.0  # + the 2 journal runs
    assert st.seconds_left == pytest.approx(st.runs_left * sum(st.run_seconds) / 3 / 2)
    assert main(["status", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "best trial so far: #1 [3, 6, 9]" in out and "2 at once" in out
    assert out.strip() == format_status(st)


def test_status_of_a_directory_without_a_study_is_one_clear_error(tmp_path):
    with pytest.raises(BocurriculumError, match="holds no study"):
        study_status(tmp_path)
