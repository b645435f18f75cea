"""``study.score``: the metric, with its direction, that the search optimises, ``model_best``
keeps and the final comparison ranks by (issue 30, item 4), and the shipped corridor
example that ranks by its success rate (item 9)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from bocurriculum.config import Score, load_config
from bocurriculum.curriculum import Curriculum
from bocurriculum.errors import ConfigError
from bocurriculum.families import get_family
from bocurriculum.study import run_study
from bocurriculum.study.trial import objective_from
from bocurriculum.training import TrainResult, train
from bocurriculum.training.run import eval_fields

ROOT = Path(__file__).resolve().parents[2]
CORRIDOR = f"{ROOT / 'examples' / 'corridor_family.py'}:FAMILY"


def test_the_score_is_checked_against_the_family_before_any_work():
    with pytest.raises(ConfigError, match=r"study.score must be one of \['return', "
                       r"'tiles_visited'.*got 'laps'"):
        load_config("smoke", overrides={"study": {"score": "laps"}})
    # a ratio averaged over the episodes where it is defined cannot score a run
    with pytest.raises(ConfigError, match="collision_ratio.*finite_only"):
        load_config("smoke", overrides={"study": {"score": "collision_ratio"}})
    with pytest.raises(ConfigError, match=r"study.score_direction must be one of "
                       r"\['maximize', 'minimize'\]; got 'down'"):
        load_config("smoke", overrides={"study": {"score_direction": "down"}})
    with pytest.raises(ConfigError, match="study.score must be 'return'"):
        load_config("smoke", overrides={"study": {"score": ""}})


def test_the_default_score_leaves_a_study_s_identity_as_before_and_another_changes_it():
    default = load_config("smoke")
    assert default.score == Score("return", "maximize")
    assert "study" not in default.identity()  # studies written before study.score resume
    other = load_config("smoke", overrides={"study": {"score": "lap_rate",
                                                      "score_direction": "minimize"}})
    assert other.identity()["study"] == {"score": "lap_rate", "score_direction": "minimize"}


def test_score_orients_values_for_the_search_and_names_its_column():
    up, down = Score("success_rate"), Score("steps", "minimize")
    assert (up.key, up.oriented(0.25), up.better) == ("success_rate", 0.25, "higher")
    assert (down.key, down.oriented(7.0), down.better) == ("steps", -7.0, "lower")
    assert Score().key == "return_mean"
    assert Score.from_config({}) == Score() == Score.from_config({"study": {}})


def _result(evaluations):
    return TrainResult(run_dir="r", scheme="s", curriculum={}, learning_rate=1e-3, seed=0,
                       timesteps=0, episodes=0, wall_seconds=0.0, final_model="",
                       best_model="", best_validation=0.0, evaluations=evaluations)


def test_the_periodic_objective_reads_the_score_and_negates_a_minimised_one():
    result = _result([{"return_mean": 5.0, "steps": 30.0, "success_rate": 0.0},
                      {"return_mean": 1.0, "steps": 12.0, "success_rate": 0.5},
                      {"return_mean": 3.0, "steps": 20.0, "success_rate": 1.0}])
    assert objective_from(result, "max_last", 3) == 5.0  # the return, by default
    assert objective_from(result, "max_last", 3, Score("success_rate")) == 1.0
    # fewest steps is best: the search maximises -steps
    assert objective_from(result, "max_last", 3, Score("steps", "minimize")) == -12.0
    assert objective_from(result, "mean_last", 2, Score("steps", "minimize")) == -16.0


def test_evaluations_log_a_score_that_is_not_a_validation_metric():
    family = get_family(CORRIDOR)
    assert eval_fields(family) == eval_fields(family, "success_rate")  # logged already
    assert eval_fields(family, "steps")[-1] == "steps"
    assert "steps" not in eval_fields(family)


def test_model_best_is_the_best_validation_by_a_minimised_score(tmp_path):
    cfg = load_config("smoke", overrides={
        "env": {"family": CORRIDOR},
        "study": {"score": "steps", "score_direction": "minimize"},
        "train": {"episodes": 16, "eval_every": 2},
        # validations that differ: a large step size and stochastic actions
        "ppo": {"learning_rate": 0.02, "curriculum_learning_rate": 0.02},
        "eval": {"policy_mode": "stochastic"},
    })
    result = train(cfg, Curriculum.constant(cfg.family.defaults, cfg.train.episodes),
                   tmp_path / "run", progress=False)
    steps = [e["steps"] for e in result.evaluations]
    assert len(steps) >= 3 and len(set(steps)) > 1, steps  # the rule has a choice to make
    assert result.best_validation == min(steps)
    with (tmp_path / "run" / "evaluations.csv").open() as f:
        assert [float(r["steps"]) for r in csv.DictReader(f)] == steps


@pytest.mark.slow  # a whole (smoke) study
def test_the_corridor_example_s_study_searches_and_ranks_by_its_success_rate(tmp_path):
    from bocurriculum.report.build import seed_scores
    from bocurriculum.report.study import load_study
    from bocurriculum.search.journal import Journal

    # max_last: each run's objective is read from its own evaluations.csv below
    cfg = load_config("smoke", overrides={"env": {"family": CORRIDOR},
                                          "search": {"objective": "max_last"}})
    assert cfg.score == Score("success_rate")  # the example's presets choose it
    out = tmp_path / "corridor"
    run_study(cfg, out, progress=False)

    journal = Journal(out / "search" / "journal.sqlite")
    done = [t for t in journal.trials() if t.status == "done"]
    assert done
    k = cfg.search.objective_k
    for trial in done:
        values = []
        for run in trial.runs:
            with (out / "search" / run.artefacts["run_dir"] / "evaluations.csv").open() as f:
                rows = list(csv.DictReader(f))
            values.append(max(float(r["success_rate"]) for r in rows[-k:]))
            assert run.value == pytest.approx(values[-1])
        assert trial.objective == pytest.approx(float(np.mean(values)))

    summary = json.loads((out / "eval" / "summary.json").read_text())
    study = load_study(out)
    scores = seed_scores(study, "hard")
    for scheme, by_seed in summary.items():
        assert scores[scheme] == {int(sd): pytest.approx(sets["hard"]["success_rate"])
                                  for sd, sets in by_seed.items()}
    report = (out / "report.md").read_text()
    assert "Mean success_rate [95% CI]" in report
    assert "The study's score is `success_rate` (study.score), higher is better" in report
