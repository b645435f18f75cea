"""The baselines train beside the search where it leaves slots free, with the same runs."""

import json
import math

import pytest

from bocurriculum.config import load_config
from bocurriculum.search.journal import Journal
from bocurriculum.study import Study, run_study
from bocurriculum.study.estimate import (
    BESIDE_STEP,
    beside_search_width,
    estimate_seconds,
    plan_counts,
    search_width,
)

pytestmark = pytest.mark.slow  # full studies: make test runs them, make test-fast leaves them out

RATES = {"train_s_per_step": 1e-3, "env_s_per_step": 1e-4}


@pytest.mark.parametrize(("preset", "parallel", "width"), [
    ("quick", 2, 0),    # 2 slots; the warm-up alone has 10 runs to run at once: none free
    ("quick", 11, 0),   # 1 free slot: 10 baseline runs would outlast the 3 BO rounds
    ("quick", 14, 4),   # 4 free: 10 runs in 3 rounds, as many as BO's
    ("paper", 16, 9),   # the search needs 7 (warm-up: 3 + 4 seeds): 10 runs, 9 at once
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
    # smoke: the search has at most 4 runs in flight (its warm-up: 2 trials x 2 seeds); 6
    # slots leave 2 for the 2 baseline runs
    cfg = load_config("smoke", overrides={"study": {"schemes": ["default", "bo"]},
                                          "search": {"parallel": 6}})
    assert search_width(cfg) == 4 and beside_search_width(cfg, 2) == 2
    out = tmp_path / "beside"
    run_study(cfg, out, progress=False)
    meta = json.loads((out / "study.json").read_text())
    assert meta["beside"] == {BESIDE_STEP: "search"}
    assert "baselines" not in meta["timings"]
    used, slots = meta["busy"][BESIDE_STEP]
    # their 2 slots for the whole search (idle ones too), at least their own time
    assert 0 < used <= slots + 0.2
    assert slots >= 2 * meta["timings"][BESIDE_STEP] - 0.2
    assert meta["busy"]["search"][1] == pytest.approx(4 * meta["timings"]["search"], abs=0.3)
    # the baselines ran while the search did
    with Journal(out / "search" / "journal.sqlite") as journal:
        runs = [r for r in journal.runs() if r.started is not None]
    search_start = min(r.started for r in runs)
    search_end = max(r.started + r.duration for r in runs)
    for seed in cfg.seed_plan().final:
        summary = out / "runs" / "default" / f"seed_{seed:02d}" / "summary.json"
        assert search_start < summary.stat().st_mtime < search_end
    report = (out / "report.md").read_text()
    assert f"| {BESIDE_STEP} |" in report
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


def test_with_ray_the_baselines_and_the_search_share_one_ray_that_lives_to_the_end(tmp_path):
    ray = pytest.importorskip("ray")
    cfg = load_config("smoke", overrides={"study": {"schemes": ["default", "bo"]},
                                          "search": {"parallel": 6, "executor": "ray"}})
    out = tmp_path / "ray"
    study = Study(cfg, out, progress=False)
    study.open()
    before = ray.is_initialized()  # another test's Ray, which the study must leave alone
    with study.baselines_beside_search():
        assert ray.is_initialized() and study.width == 4
        with study._executor() as ex:  # the search's executor: on the study's Ray too
            ex.submit("sqrt", math.sqrt, 9.0)
            done = []
            while not done:
                done = ex.wait(30)
        assert done[0].ok and done[0].value == 3.0
        assert ray.is_initialized()  # that executor's end left the study's Ray running
    assert ray.is_initialized() == before  # the study's own Ray stopped once both were done
    assert study.width == 6
    meta = json.loads((out / "study.json").read_text())
    assert meta["beside"] == {BESIDE_STEP: "search"}
    for seed in cfg.seed_plan().final:
        assert (out / "runs" / "default" / f"seed_{seed:02d}" / "summary.json").exists()


def test_a_resumed_search_trains_the_missing_baselines_first_on_every_slot(tmp_path):
    cfg = load_config("smoke", overrides={"study": {"schemes": ["default", "bo"]},
                                          "search": {"parallel": 5}})
    study = Study(cfg, tmp_path, progress=False)
    study.open()
    (tmp_path / "search").mkdir()
    (tmp_path / "search" / "journal.sqlite").touch()  # the search had begun in a session before
    with study.baselines_beside_search():
        assert study.width == 5  # the search has all the slots
        meta = json.loads((tmp_path / "study.json").read_text())
        assert "baselines" in meta["timings"] and not meta.get("beside")
