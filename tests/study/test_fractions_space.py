"""A BO study in the fractions space (every schedule of the stages)."""

import json

import pytest

from bocurriculum.config import load_config
from bocurriculum.curriculum import Curriculum
from bocurriculum.search import Journal
from bocurriculum.study import run_study


@pytest.mark.slow
def test_a_fractions_search_trains_the_schedules_of_its_points(tmp_path):
    cfg = load_config("smoke", overrides={"search": {"space": "fractions"},
                                          "study": {"schemes": ["bo"]}})
    space = cfg.search_space
    run_study(cfg, tmp_path, progress=False)
    best = json.loads((tmp_path / "search" / "best.json").read_text())
    assert best["space"] == "fractions"
    chosen = space.curriculum(best["point"])
    assert best["schedule"] == [list(r) for r in chosen.table()]
    ran = Curriculum.from_dict(json.loads(
        (tmp_path / "runs" / "bo" / "seed_03" / "summary.json").read_text())["curriculum"])
    assert ran == chosen
    with Journal(tmp_path / "search" / "journal.sqlite", read_only=True) as journal:
        trials = journal.trials()
    box = space.bounds()
    assert all(lo <= v <= hi for t in trials for v, (lo, hi) in zip(t.point, box))
    for t in trials:  # every trial trained its point's schedule
        run = tmp_path / "search" / "trials" / f"trial_{t.id:03d}" / f"seed_{t.seeds[0]:02d}"
        got = json.loads((run / "summary.json").read_text())["curriculum"]
        assert Curriculum.from_dict(got) == space.curriculum(t.point)
    assert "## Did the search find a signal?" in (tmp_path / "report.md").read_text()
