"""The baselines train beside the search where it leaves slots free, with the same runs."""

import json

import pytest

from bocurriculum.config import load_config
from bocurriculum.search.journal import Journal
from bocurriculum.study import Study, run_study
from bocurriculum.study.estimate import beside_search_width, estimate_seconds, plan_counts

RATES = {"train_s_per_step": 1e-3, "env_s_per_step": 1e-4}


@pytest.mark.parametrize(("preset", "parallel", "width"), [
    ("quick", 2, 0),    # 2 slots, BO has batch 2 x 2 seeds in flight: none free
    ("quick", 5, 0),    # 1 free slot: 10 baseline runs would outlast the 3 BO rounds
    ("quick", 8, 4),    # 4 free: 10 runs in 3 rounds, as many as BO's
    ("paper", 16, 10),  # batch 1 x 1 seed: all 10 baseline runs at once beside the search
])
def test_the_baselines_use_the_slots_the_search_leaves_when_they_fit(preset, parallel, width):
    cfg = load_config(preset, overrides={"search": {"parallel": parallel}})
    assert beside_search_width(cfg, plan_counts(cfg)["baseline_runs"]) == width
    est = estimate_seconds(cfg, RATES)
    assert (est["baselines"] == 0) == (width > 0)  # beside the search, they add no time


def test_no_baselines_or_no_search_trains_nothing_beside():
    cfg = load_config("paper", overrides={"search": {"parallel": 16}})
    assert beside_search_width(cfg, 0) == 0
    no_bo = cfg.replace(study={"schemes": ["default", "manual"]})
    assert beside_search_width(no_bo, 10) == 0


def _summary(run_dir):
    data = json.loads((run_dir / "summary.json").read_text())
    return {k: v for k, v in data.items()
            if "wall" not in k and "seconds" not in k and k not in ("run_dir", "best_model", "final_model")}


def test_a_study_trains_its_baselines_beside_its_search_with_the_same_results(tmp_path):
    # smoke: BO runs one trial x one seed at a time; 3 slots leave 2 for the 2 baseline runs
    cfg = load_config("smoke", overrides={"study": {"schemes": ["default", "bo"]},
                                          "search": {"parallel": 3}})
    assert beside_search_width(cfg, 2) == 2
    out = tmp_path / "beside"
    run_study(cfg, out, progress=False)
    meta = json.loads((out / "study.json").read_text())
    assert meta["beside"] == {"baselines": "search"}
    assert meta["busy"]["baselines"][1] == pytest.approx(2 * meta["timings"]["baselines"], abs=0.2)
    assert meta["busy"]["search"][1] == pytest.approx(1 * meta["timings"]["search"], abs=0.2)
    # the baselines ran while the search did
    with Journal(out / "search" / "journal.sqlite") as journal:
        runs = [r for r in journal.runs() if r.started is not None]
    search_start = min(r.started for r in runs)
    search_end = max(r.started + r.duration for r in runs)
    for seed in cfg.seed_plan().final:
        summary = out / "runs" / "default" / f"seed_{seed:02d}" / "summary.json"
        assert search_start < summary.stat().st_mtime < search_end
    report = (out / "report.md").read_text()
    assert "| baselines (beside the search) |" in report
    # the same runs as baselines trained first, on their own
    alone = tmp_path / "alone"
    study = Study(cfg.replace(search={"parallel": 1}), alone, progress=False)
    study.open()
    study.baselines()
    for seed in cfg.seed_plan().final:
        name = f"seed_{seed:02d}"
        assert _summary(out / "runs" / "default" / name) == _summary(
            alone / "runs" / "default" / name)
        assert (out / "runs" / "default" / name / "episodes.csv").read_bytes() == (
            alone / "runs" / "default" / name / "episodes.csv").read_bytes()
