"""bocurriculum export-optuna: a search journal as an Optuna study (search/export.py)."""

import datetime as dt
import json
import subprocess
import sys

import pytest

import bocurriculum
from bocurriculum.cli import build_parser, main
from bocurriculum.errors import ConfigError, MissingExtraError
from bocurriculum.search import Journal
from bocurriculum.search.export import export_optuna

optuna = pytest.importorskip("optuna")
TrialState = optuna.trial.TrialState


def make_journal(path, bounds=((1, 10), (5, 20), (12, 30))):
    """A journal of five trials, one of each state and a retried run: no training."""
    with Journal(path) as j:
        if bounds is not None:
            j.ensure_config({"optimizer": {"bounds": [list(b) for b in bounds]}, "batch": 1})
        done = j.add_trial("warmup", [2, 8, 15], seeds=[0, 1])
        j.mark_running(done, 0)
        j.record_failure(done, 0, "worker died", max_retries=2)  # retried, then done
        j.mark_running(done, 0)
        j.mark_done(done, 0, 10.0)
        j.mark_running(done, 1)
        j.mark_done(done, 1, 14.0)
        failed = j.add_trial("bo", [3, 9, 16], seeds=[0, 1])
        j.mark_running(failed, 0)
        j.mark_done(failed, 0, 7.5)
        j.mark_running(failed, 1)
        j.record_failure(failed, 1, "NaN in the loss", max_retries=0)
        running = j.add_trial("bo", [4, 10, 17], seeds=[0, 1])
        j.mark_running(running, 1)
        j.mark_done(running, 1, 3.0)
        j.mark_running(running, 0)
        j.add_trial("confirm", [2, 8, 15], seeds=[2])  # pending
        race = j.add_trial("race", [0, 8, 40], seeds=[3])  # outside the box: an incumbent
        j.mark_running(race, 3)
        j.mark_done(race, 3, 20.0)
        return [t.to_dict() for t in j.trials()]


@pytest.fixture
def journal(tmp_path):
    path = tmp_path / "study" / "search" / "journal.sqlite"
    make_journal(path)
    return path


def load(db, name):
    return optuna.load_study(storage=f"sqlite:///{db}", study_name=name)


def test_every_trial_is_exported_with_its_point_value_state_and_seeds(journal, tmp_path):
    with Journal(journal, read_only=True) as j:
        before = [t.to_dict() for t in j.trials()]
    db = tmp_path / "out" / "optuna.db"
    name = export_optuna(journal, db)
    assert name == "study"  # the study directory's name
    study = load(db, name)
    assert study.direction == optuna.study.StudyDirection.MAXIMIZE
    trials = study.get_trials(deepcopy=False)
    assert [t.number for t in trials] == [0, 1, 2, 3, 4]
    assert [t.state for t in trials] == [TrialState.COMPLETE, TrialState.FAIL,
                                         TrialState.RUNNING, TrialState.WAITING,
                                         TrialState.COMPLETE]
    assert [t.params for t in trials] == [
        {"t1": p[0], "t2": p[1], "t3": p[2]} for p in
        ([2, 8, 15], [3, 9, 16], [4, 10, 17], [2, 8, 15], [0, 8, 40])]
    assert [t.value for t in trials] == [12.0, None, None, None, 20.0]
    assert study.best_trial.number == 4
    for t, rec in zip(trials, before):
        a = t.user_attrs
        assert a["journal_trial"] == rec["id"] and a["phase"] == rec["phase"]
        assert a["seeds"] == rec["seeds"] and a["point"] == rec["point"]
        assert a["stderr"] == rec["stderr"] and a["error"] == rec["error"]
    assert [t.user_attrs["seed_values"] for t in trials] == [
        [10.0, 14.0], [7.5, None], [None, 3.0], [None], [20.0]]
    assert [t.user_attrs["seed_status"] for t in trials] == [
        ["done", "done"], ["done", "failed"], ["running", "done"], ["pending"], ["done"]]
    assert trials[0].user_attrs["stderr"] == pytest.approx(2.0)
    assert trials[0].user_attrs["failures"] == 1 and trials[0].user_attrs["attempts"] == 3
    assert trials[1].user_attrs["error"] == "seed 1: NaN in the loss"
    # the search's stored box, widened to the race's point outside it
    dist = trials[0].distributions
    assert [(dist[n].low, dist[n].high) for n in ("t1", "t2", "t3")] == [
        (0, 10), (5, 20), (12, 40)]
    assert isinstance(dist["t1"], optuna.distributions.IntDistribution)
    # the journal's times: a pending trial has not started; a finished one ends after it began
    assert trials[3].datetime_start is None
    first = before[0]
    assert trials[0].datetime_start == dt.datetime.fromtimestamp(
        min(r["started"] for r in first["runs"]))
    assert trials[0].datetime_complete == dt.datetime.fromtimestamp(first["finished"])
    assert trials[2].datetime_start is not None and trials[2].datetime_complete is None
    assert study.user_attrs == {
        "study_dir": str(journal.parent.parent.resolve()),
        "journal": str(journal.resolve()),
        "bocurriculum_version": bocurriculum.__version__,
        "bounds": {"t1": [0, 10], "t2": [5, 20], "t3": [12, 40]},
    }
    with Journal(journal, read_only=True) as j:
        assert [t.to_dict() for t in j.trials()] == before  # only read


def test_without_stored_bounds_the_points_range_is_used(tmp_path):
    path = tmp_path / "journal.sqlite"
    with Journal(path) as j:
        for point in ([3, 7], [5, 7]):
            t = j.add_trial("random", point, seeds=[0])
            j.mark_running(t, 0)
            j.mark_done(t, 0, 1.0)
    db = tmp_path / "o.db"
    assert export_optuna(path, db, "mine", param_prefix="u") == "mine"
    dist = load(db, "mine").trials[0].distributions
    assert [(dist[n].low, dist[n].high) for n in ("u1", "u2")] == [(3, 5), (7, 8)]


def test_a_second_study_of_the_same_name_is_refused_and_another_name_is_added(journal,
                                                                              tmp_path):
    db = tmp_path / "o.db"
    export_optuna(journal, db, "first")
    with pytest.raises(ConfigError, match=r"already holds an Optuna study named 'first'; pass "
                                          r"another --study-name or remove the file"):
        export_optuna(journal, db, "first")
    assert len(load(db, "first").trials) == 5  # untouched
    export_optuna(journal, db, "second")
    names = {s.study_name for s in optuna.get_all_study_summaries(f"sqlite:///{db}")}
    assert names == {"first", "second"}


def test_a_failed_export_leaves_no_half_study(journal, tmp_path, monkeypatch):
    db = tmp_path / "o.db"

    def boom(self, trials):
        self.add_trial(next(iter(trials)))
        raise RuntimeError("disk full")

    monkeypatch.setattr(optuna.study.Study, "add_trials", boom)
    with pytest.raises(RuntimeError, match="disk full"):
        export_optuna(journal, db, "half")
    monkeypatch.undo()
    assert optuna.get_all_study_summaries(f"sqlite:///{db}") == []
    export_optuna(journal, db, "half")  # the name is free again
    assert len(load(db, "half").trials) == 5


def test_a_missing_journal_is_refused(tmp_path):
    with pytest.raises(ConfigError, match=r"no search journal at .*; run the study's search"):
        export_optuna(tmp_path / "search" / "journal.sqlite", tmp_path / "o.db")
    assert not (tmp_path / "o.db").exists()


def test_the_journal_and_other_sqlite_files_are_never_written_to(journal, tmp_path):
    with pytest.raises(ConfigError, match="is the search journal itself"):
        export_optuna(journal, journal)
    other = tmp_path / "other.sqlite"
    make_journal(other)
    size = other.stat().st_size
    with pytest.raises(ConfigError, match="SQLite file of another program.*not an Optuna "
                                          "storage"):
        export_optuna(journal, other)
    assert other.stat().st_size == size
    text = tmp_path / "notes.db"
    text.write_text("not a database, just notes\n" * 10)
    with pytest.raises(ConfigError, match="is not an SQLite file"):
        export_optuna(journal, text)
    assert text.read_text() == "not a database, just notes\n" * 10


def test_without_optuna_the_export_names_the_extra(journal, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "optuna", None)  # import optuna raises ImportError
    with pytest.raises(MissingExtraError, match=r'pip install "bocurriculum\[optuna\]"'):
        export_optuna(journal, tmp_path / "o.db")
    assert not (tmp_path / "o.db").exists()


def test_the_package_and_the_cli_import_without_optuna():
    code = ("import sys; sys.modules['optuna'] = None; import bocurriculum.search.export, "
            "bocurriculum.cli, bocurriculum.search; print('ok')")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=False, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "ok"


def test_cli_exports_a_study_dir_and_says_how_to_view_it(journal, tmp_path, capsys):
    study = journal.parent.parent
    (study / "study.json").write_text(json.dumps(
        {"config": {"search": {"space": "fractions"}}}))
    db = tmp_path / "o.db"
    assert main(["export-optuna", str(study), "--out", str(db)]) == 0
    out = capsys.readouterr().out
    assert f"to {db} as Optuna study 'study'" in out
    assert f"optuna-dashboard sqlite:///{db}" in out
    trials = load(db, "study").trials
    assert len(trials) == 5 and trials[0].params == {"u1": 2, "u2": 8, "u3": 15}
    # the same name again: one error line, exit 2; another --study-name: a second study
    assert main(["export-optuna", str(study), "--out", str(db)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "pass another --study-name" in err
    assert len(err.strip().splitlines()) == 1
    assert main(["export-optuna", str(study), "--out", str(db), "--study-name", "again"]) == 0
    assert load(db, "again").trials[0].params == {"u1": 2, "u2": 8, "u3": 15}


def test_cli_refuses_a_dir_without_a_journal(tmp_path, capsys):
    assert main(["export-optuna", str(tmp_path), "--out", str(tmp_path / "o.db")]) == 2
    assert "has no search journal (search/journal.sqlite)" in capsys.readouterr().err
    assert main(["export-optuna", str(tmp_path / "nope"), "--out", str(tmp_path / "o.db")]) == 2
    assert "is not a directory" in capsys.readouterr().err
    assert not (tmp_path / "o.db").exists()


def test_cli_help_of_export_optuna(capsys):
    with pytest.raises(SystemExit) as exit_:
        build_parser().parse_args(["export-optuna", "--help"])
    assert exit_.value.code == 0
    said = capsys.readouterr().out
    assert "--study-name" in said and "optuna-dashboard" in said and "--out FILE.db" in said
    with pytest.raises(SystemExit) as exit_:  # --out is required
        build_parser().parse_args(["export-optuna", "somewhere"])
    assert exit_.value.code == 2
