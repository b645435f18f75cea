"""The study directory's layout and its versioned artefacts (bocurriculum.artefacts): every
path from one object, each artefact read through its class, and the files earlier versions of
the package wrote (version 0, no format recorded) read through their migrations."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bocurriculum import artefacts
from bocurriculum.artefacts import EvalSummary, Posterior, PosteriorPair, SearchPick, StudyLayout
from bocurriculum.errors import ConfigError

#: search/best.json as the smoke study writes it now (shortened lists).
BEST = {"trial": 7, "point": [3, 6, 9], "objective": 12.5, "stderr": 1.25, "phase": "confirm",
        "recommended": {"trial": 5, "point": [3, 6, 9], "posterior_mean": 11.0, "mean": 10.0,
                        "stderr": 2.0},
        "ranked": [{"trial": 5, "point": [3, 6, 9], "posterior_mean": 11.0, "mean": 10.0,
                    "stderr": 2.0}],
        "confirmed": [{"trial": 7, "point": [3, 6, 9], "mean": 12.5, "stderr": 1.25,
                       "values": [11.25, 13.75], "status": "done"}],
        "diagnostics": {"flat": True, "test": "F", "p_value": 0.5},
        "race": None, "warmup": [[2, 4, 8], [3, 6, 9]], "space": "changepoints",
        "schedule": [["0-2", "kappa 0.1"], ["3-11", "kappa 0.3"]],
        "rule": "best confirmed mean among the top 2"}
RANDOM = {"trial": 9, "point": [1, 5, 9], "objective": 8.0, "stderr": 0.5, "phase": "random",
          "ranked": [{"trial": 9, "point": [1, 5, 9], "mean": 8.0, "stderr": 0.5}],
          "confirmed": [], "race": None, "rule": "highest observed mean"}
EVAL = {"default": {"3": {"hard": {"set": "hard", "mode": "mean", "episodes": 4,
                                   "return_mean": 6.25}}},
        "bo": {"4": {"hard": {"set": "hard", "mode": "mean", "episodes": 4,
                              "return_mean": 7.5},
                     "easy": {"set": "easy", "mode": "mean", "episodes": 4,
                              "return_mean": 9.0}}}}


def _bytes(data) -> bytes:
    return json.dumps(data, indent=2).encode()  # as write_json_atomic writes it


# ---------------------------------------------------------------------------- the layout
def test_the_layout_names_every_path_of_a_study(tmp_path):
    lay = StudyLayout(tmp_path)
    rel = {name: getattr(lay, name).relative_to(tmp_path).as_posix() for name in (
        "study_json", "runs", "search", "journal", "trials", "best", "random_best",
        "posterior", "eval", "eval_summary", "fingerprints", "video", "prefixes", "report_md",
        "report_html", "figures")}
    assert rel == {
        "study_json": "study.json", "runs": "runs", "search": "search",
        "journal": "search/journal.sqlite", "trials": "search/trials",
        "best": "search/best.json", "random_best": "search/random_best.json",
        "posterior": "search/posterior.npz", "eval": "eval",
        "eval_summary": "eval/summary.json", "fingerprints": "eval/fingerprints.json",
        "video": "eval/bo_hard.gif", "prefixes": "prefixes", "report_md": "report.md",
        "report_html": "report.html", "figures": "figures"}
    assert lay.run_dir("manual", 3) == tmp_path / "runs" / "manual" / "seed_03"
    assert lay.run_summary("bo", 12) == tmp_path / "runs" / "bo" / "seed_12" / "summary.json"
    assert lay.trial_run_dir(4, 1) == tmp_path / "search" / "trials" / "trial_004" / "seed_01"
    assert lay.eval_dir("bo", 5) == tmp_path / "eval" / "bo" / "seed_05"
    assert lay.video_of("manual") == tmp_path / "eval" / "manual_hard.gif"
    assert StudyLayout.of_journal(lay.journal).root == tmp_path.resolve()
    assert StudyLayout.of_journal(tmp_path / "elsewhere.sqlite") is None


def test_the_layout_finds_runs_and_seeds(tmp_path):
    lay = StudyLayout(tmp_path)
    for d in (lay.run_dir("default", 4), lay.run_dir("default", 3), lay.trial_run_dir(1, 0),
              lay.eval_dir("bo", 3), tmp_path / "runs" / "default" / "seed_x"):
        d.mkdir(parents=True)
    (lay.run_dir("default", 3) / "summary.json").write_text("{}")
    (lay.trial_run_dir(1, 0) / "summary.json").write_text("{}")
    assert list(lay.run_seeds("default")) == [3, 4]  # seed_x is no seed
    assert artefacts.seed_dirs(tmp_path / "nowhere") == {}
    assert list(lay.run_summaries()) == [lay.run_summary("default", 3),
                                        lay.trial_run_dir(1, 0) / "summary.json"]
    assert lay.schemes_found() == {"default", "bo"}


# ---------------------------------------------------------------- the picks (best.json)
@pytest.mark.parametrize("version", [0, 1])
def test_a_current_pick_reads_and_writes_back_byte_for_byte(version):
    pick = SearchPick.from_json(BEST, version)
    assert pick.point == (3, 6, 9) and pick.diagnostics["test"] == "F"
    assert _bytes(pick.to_json()) == _bytes(BEST)
    random = artefacts.RandomPick.from_json(RANDOM, version)
    assert _bytes(random.to_json()) == _bytes(RANDOM)


def test_the_first_best_json_migrates_to_a_pick_with_nothing_recorded():
    first = {"trial": 4, "point": [2, 5, 8], "objective": 300.0, "run_dir": "trials/x"}
    pick = SearchPick.from_json(first, 0)
    assert (pick.trial, pick.point, pick.objective) == (4, (2, 5, 8), 300.0)
    assert pick.diagnostics is None and pick.space is None and pick.phase is None
    assert pick.ranked == () and pick.warmup == () and pick.rule == ""
    assert list(pick.to_json()) == list(SearchPick.KEYS)  # run_dir dropped
    # the shape of the replicated trials (stderr, phase, ranking, confirmation), no race
    replicated = {k: v for k, v in BEST.items()
                  if k not in ("diagnostics", "race", "warmup", "space", "schedule")}
    pick = SearchPick.from_json(replicated, 0)
    assert pick.confirmed == tuple(BEST["confirmed"]) and pick.race is None
    random = artefacts.RandomPick.from_json({k: v for k, v in RANDOM.items() if k != "race"}, 0)
    assert random.race is None and random.rule == RANDOM["rule"]


def test_a_current_pick_is_read_strictly_and_a_newer_one_refused():
    with pytest.raises(KeyError, match="race"):
        SearchPick.from_json({k: v for k, v in BEST.items() if k != "race"}, 1)
    with pytest.raises(KeyError, match="point"):
        SearchPick.from_json({"trial": 1, "objective": 2.0}, 0)  # no version lacked it
    with pytest.raises(ValueError, match="a newer bocurriculum wrote it"):
        SearchPick.from_json(BEST, SearchPick.FORMAT + 1)
    with pytest.raises(ValueError, match="not one this version reads"):
        artefacts.migrate("x", {}, -1, 1, {})


# ------------------------------------------------------------------- eval/summary.json
@pytest.mark.parametrize("version", [0, 1])
def test_the_eval_summary_reads_by_seed_and_writes_back_byte_for_byte(version):
    summary = EvalSummary.from_json(EVAL, version)
    assert summary.labels("bo", 4)["easy"]["return_mean"] == 9.0
    assert summary.labels("bo", 3) == {} and summary.labels("random", 4) == {}
    assert _bytes(summary.to_json()) == _bytes(EVAL)


def test_adding_agents_keeps_the_order_the_file_had():
    summary = EvalSummary()
    summary = summary.with_agent("default", 3, {"hard": EVAL["default"]["3"]["hard"]})
    summary = summary.with_agent("bo", 4, {"hard": EVAL["bo"]["4"]["hard"]})
    summary = summary.with_agent("bo", 4, {"easy": EVAL["bo"]["4"]["easy"]})
    assert _bytes(summary.to_json()) == _bytes(EVAL)


def test_a_summary_from_before_seeds_is_refused_naming_why():
    with pytest.raises(ValueError, match="before the final comparison had seeds"):
        EvalSummary.from_json({"bo": {"hard": {"set": "hard", "return_mean": 1.0}}}, 0)


# -------------------------------------------------------------------------- study.json
def test_an_old_study_json_migrates_and_is_written_with_its_format():
    first = {"config": {"preset": "smoke"}, "setting": "both", "timings": {"search": 3}}
    meta = artefacts.StudyMeta.from_json(first)  # no "format": version 0
    assert meta.reference == "bo"  # studies before study.reference compared with BO
    assert meta.rounds == () and meta.schemes == () and meta.parallel is None
    assert meta.fingerprint is None and meta.busy == {} and meta.formats == {}
    assert meta.timings == {"search": 3.0}
    data = meta.to_json()
    assert data["format"] == artefacts.StudyMeta.FORMAT and data["reference"] == "bo"
    assert artefacts.StudyMeta.from_json(json.loads(json.dumps(data))) == meta
    later = {**first, "reference": "manual", "schemes": ["default", "manual"], "parallel": 2,
             "busy": {"search": [1.0, 6.0], "bad": "x"}, "fingerprint": {"numerics": "p"}}
    meta = artefacts.StudyMeta.from_json(later)
    assert (meta.reference, meta.schemes, meta.parallel) == ("manual", ("default", "manual"), 2)
    assert meta.busy == {"search": (1.0, 6.0)} and meta.fingerprint == {"numerics": "p"}
    with pytest.raises(KeyError):
        artefacts.StudyMeta.from_json({"setting": "both"})  # no version lacked the config


def test_formats_are_recorded_for_the_artefacts_not_written_yet(tmp_path):
    lay = StudyLayout(tmp_path)
    lay.search.mkdir()
    lay.best.write_text(json.dumps(BEST))  # written by an earlier version: stays version 0
    lay.run_dir("default", 3).mkdir(parents=True)
    lay.run_summary("default", 3).write_text("{}")
    meta = lay.record_formats(artefacts.StudyMeta(config={}, setting="both"))
    assert meta.formats == {"random_best": 1, "eval_summary": 1, "posterior": 1}
    lay.write_meta(meta)
    assert lay.format_of("best") == 0 and lay.format_of("eval_summary") == 1
    assert lay.format_of("run_summary") == 0
    # a fresh study records every one; what is recorded is kept
    fresh = StudyLayout(tmp_path / "fresh").record_formats(artefacts.StudyMeta(config={}, setting="b"))
    assert fresh.formats == {"best": 1, "random_best": 1, "eval_summary": 1, "posterior": 1,
                             "run_summary": artefacts.RUN_SUMMARY_FORMAT}
    assert lay.record_formats(meta) == meta


def test_update_meta_writes_only_what_changed(tmp_path):
    lay = StudyLayout(tmp_path)
    assert lay.update_meta(lambda m: None) is None and not lay.study_json.exists()
    lay.update_meta(lambda m: artefacts.StudyMeta(config={"a": 1}, setting="both"))
    before = lay.study_json.stat().st_mtime_ns
    lay.update_meta(lambda m: m)
    assert lay.study_json.stat().st_mtime_ns == before
    assert lay.read_meta() == artefacts.StudyMeta(config={"a": 1}, setting="both")


# ------------------------------------------------------------------ search/posterior.npz
def _pair(i, j, n=3):
    g = np.linspace(0.0, 1.0, n)
    return PosteriorPair((i, j), g, g + 1, np.outer(g, g), np.ones((n, n)))


def test_the_posterior_writes_the_pipelines_names_and_reads_them_back(tmp_path):
    post = Posterior((_pair(0, 1), _pair(0, 2)), X=np.zeros((2, 3)), y=np.ones(2),
                     bounds=np.ones((3, 2)), noise_var=np.ones(2))
    lay = StudyLayout(tmp_path)
    lay.search.mkdir()
    lay.write_posterior(post)
    with np.load(lay.posterior) as data:
        assert data.files == ["X", "y", "bounds", "noise_var", "mean_01", "std_01",
                              "grid_01_i", "grid_01_j", "mean_02", "std_02", "grid_02_i",
                              "grid_02_j"]
    for version in (0, 1):
        back = Posterior.from_arrays(post.to_arrays(), version)
        assert [p.dims for p in back.pairs] == [(0, 1), (0, 2)]
        np.testing.assert_array_equal(back.pairs[1].grid_j, post.pairs[1].grid_j)
    assert lay.read_posterior().noise_var.shape == (2,)


def test_an_old_posterior_migrates_from_every_spelling_it_had():
    g = np.linspace(0.0, 1.0, 3)
    arrays = {"X": np.zeros((2, 3)), "y": np.ones(2),  # no noise_var: before measured noise
              "mean_0_1": np.ones((3, 3)), "std_0_1": np.ones((3, 3)), "grid_0": g,
              "grid_1": g, "mean_12": np.ones((3, 3)), "std_12": np.ones((3, 3)),
              "grid_12_1": g, "grid_12_2": g,
              "mean_02": np.ones((2, 2)), "std_02": np.ones((3, 3)), "grid_2": g}  # broken
    post = Posterior.from_arrays(arrays, 0)
    assert [p.dims for p in post.pairs] == [(0, 1), (1, 2)] and post.noise_var is None
    with pytest.raises(ValueError, match=r"pair \(0, 2\)"):
        Posterior.from_arrays({"mean_02": np.ones((2, 2)), "std_02": np.ones((3, 3)),
                               "grid_02_i": g, "grid_02_j": g}, 1)


# ------------------------------------------------------------------------ run summaries
def test_a_run_summary_from_before_fingerprints_and_prefixes_migrates():
    from bocurriculum.training import TrainResult

    old = {"run_dir": "r", "scheme": "manual", "curriculum": {}, "learning_rate": 3e-4,
           "seed": 1, "timesteps": 40, "episodes": 4, "wall_seconds": 1.0, "final_model": "",
           "best_model": "", "best_validation": 2.0}
    data = artefacts.run_summary_from_json(old, 0)
    assert data["fingerprint"] == {} and data["forked_episodes"] == 0 and data["resumed"] == 0
    res = TrainResult.from_json(old, 0)
    assert res.fingerprint == {} and res.evaluations == [] and TrainResult.FORMAT == 1
    with pytest.raises(ValueError, match="newer"):
        TrainResult.from_json(old, artefacts.RUN_SUMMARY_FORMAT + 1)


# ------------------------------------------------------- reading a damaged or wrong file
def test_the_layout_names_a_file_that_does_not_hold_its_artefact(tmp_path):
    lay = StudyLayout(tmp_path)
    lay.search.mkdir()
    lay.write_meta(artefacts.StudyMeta(config={}, setting="both", formats={"best": 1}))
    lay.best.write_text(json.dumps({k: v for k, v in BEST.items() if k != "rule"}))
    with pytest.raises(ConfigError, match=r"best.json \(the curriculum the search picked\) "
                                          r"does not hold what it should \(missing 'rule'\); "
                                          "move it away and rerun"):
        lay.check()
    lay.write_meta(artefacts.StudyMeta(config={}, setting="both"))  # version 0: the migration fills it
    assert lay.read_best().rule == ""
    lay.eval.mkdir()
    lay.eval_summary.write_text("[1, 2]")
    with pytest.raises(ConfigError, match="the summary of the final evaluation"):
        lay.check()
