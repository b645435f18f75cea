"""A small synthetic study directory (plausible fake numbers, real file formats)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from bocurriculum.config import StudyConfig
from bocurriculum.curriculum import Curriculum, get_setting
from bocurriculum.evaluation.metrics import EpisodeResult, summarize, write_csv
from bocurriculum.evaluation.sets import episode_specs
from bocurriculum.search.journal import Journal
from bocurriculum.training.run import EPISODE_FIELDS, EVAL_FIELDS

BUDGET = 120
N_TEST = 40
N_BUCKET = 12
# file label -> evaluation set, as the pipeline names them (setting "both")
SETS = {"easy": "easy", "hard": "hard", "hard_stochastic": "hard",
        **{f"bucket{i}": f"bucket{i}" for i in range(1, 6)}}
# true mean returns: BO > manual > default by clear margins
OFFSET = {"default": 0.0, "manual": 150.0, "bo": 190.0}


def write_run(run_dir: Path, curriculum: Curriculum, level: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    run_dir.mkdir(parents=True)
    curriculum.save(run_dir / "curriculum.json")
    with (run_dir / "episodes.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=EPISODE_FIELDS)
        w.writeheader()
        for e in range(BUDGET):
            psi = curriculum.params_at(e)
            w.writerow({"episode": e, "timestep": 50 * (e + 1), "stage": curriculum.stage_index(e),
                        **psi, "return": round(level * e / BUDGET + rng.normal(0, 60), 2),
                        "length": 200, "tiles_visited": 100, "tiles_total": 300,
                        "obstacles": 10, "collisions": 1, "grass_steps": 20, "steps": 200,
                        "lap_complete": False})
    evals = []
    with (run_dir / "evaluations.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=EVAL_FIELDS)
        w.writeheader()
        for k, e in enumerate(range(10, BUDGET + 1, 10)):
            row = {"evaluation": k, "episode": e, "timestep": 50 * e,
                   "return_mean": round(level * e / BUDGET + rng.normal(0, 30), 2),
                   "return_std": 60.0, "tiles_visited": 100, "collisions": 1, "lap_rate": 0.0}
            w.writerow(row)
            evals.append(row)
    (run_dir / "summary.json").write_text(json.dumps({
        "run_dir": str(run_dir), "scheme": run_dir.name, "curriculum": curriculum.to_dict(),
        "learning_rate": 3e-4, "seed": 0, "timesteps": 50 * BUDGET, "episodes": BUDGET,
        "wall_seconds": 12.5, "final_model": "", "best_model": "",
        "best_validation": max(r["return_mean"] for r in evals), "evaluations": evals,
        "switches": [], "resumed": 0}))


def write_eval(root: Path, schemes=("default", "manual", "bo")) -> None:
    rng = np.random.default_rng(7)
    summary: dict = {}
    for name, set_name in SETS.items():
        specs = episode_specs(set_name, N_BUCKET if name.startswith("bucket") else N_TEST)
        base = rng.normal(350, 120, size=len(specs))  # per-episode difficulty, shared: paired
        for scheme in schemes:
            rets = base + OFFSET[scheme] + rng.normal(0, 40, size=len(specs))
            results = [
                EpisodeResult(seed=s.seed, turn_rate=s.turn_rate, obstacle_prob=s.obstacle_prob,
                              episode_return=float(r), length=1000, steps=1000,
                              tiles_visited=int(150 + r / 5), tiles_total=300, obstacles=12,
                              collisions=int(rng.integers(0, 3)),
                              grass_steps=int(rng.integers(0, 300)),
                              lap_complete=bool(r > 600))
                for s, r in zip(specs, rets)
            ]
            write_csv(results, root / "eval" / f"{scheme}_{name}.csv")
            mode = "stochastic" if name.endswith("stochastic") else "mean"
            summary.setdefault(scheme, {})[name] = {"set": set_name, "mode": mode,
                                                    **summarize(results)}
    (root / "eval" / "summary.json").write_text(json.dumps(summary))


def write_search(root: Path) -> None:
    setting = get_setting("both")
    search = root / "search"
    points = [(19, 40, 88), (24, 48, 95), (21, 50, 92), (20, 45, 90), (26, 52, 99)]
    objectives = [310.0, 355.0, 402.0, None, 371.0]  # trial 4 fails
    with Journal(search / "journal.sqlite") as journal:
        for k, (point, obj) in enumerate(zip(points, objectives)):
            tid = journal.add_trial("warmup" if k < 2 else "bo", point)
            journal.mark_running(tid)
            if obj is None:
                journal.record_failure(tid, "worker died: out of memory", max_retries=0)
            else:
                journal.mark_done(tid, obj, {"validation": [obj - 10, obj]},
                                  {"run_dir": f"trials/trial_{tid:03d}"})
    best_dir = search / "trials" / "trial_003"
    write_run(best_dir, setting.curriculum(points[2], BUDGET), 600.0, seed=3)
    (search / "best.json").write_text(json.dumps(
        {"trial": 3, "point": list(points[2]), "objective": 402.0,
         "run_dir": "search/trials/trial_003"}))
    # posterior.npz exactly as bocurriculum.study.pipeline writes it (keys grid_ij_i, grid_ij_j)
    bounds = setting.scaled_bounds(BUDGET)
    done = [(p, o) for p, o in zip(points, objectives) if o is not None]
    arrays = {"X": np.array([p for p, _ in done], float), "y": np.array([o for _, o in done]),
              "bounds": np.array(bounds, float)}
    for i, j in ((0, 1), (0, 2), (1, 2)):
        gi, gj = np.linspace(*bounds[i], 15), np.linspace(*bounds[j], 15)
        a, b = np.meshgrid(gi, gj, indexing="ij")
        arrays[f"mean_{i}{j}"] = 400 - 0.5 * (a - gi.mean()) ** 2 - 0.2 * (b - gj.mean()) ** 2
        arrays[f"std_{i}{j}"] = 20 + 0.1 * np.abs(a - b)
        arrays[f"grid_{i}{j}_i"], arrays[f"grid_{i}{j}_j"] = gi, gj
    np.savez(search / "posterior.npz", **arrays)


def make_study(root: Path, *, bo: bool = True, evaluation: bool = True) -> Path:
    """Writes a synthetic study to ``root``; ``bo=False`` leaves out the search and BO results."""
    setting = get_setting("both")
    root.mkdir(parents=True, exist_ok=True)
    timings = {"default": 11.0, "manual": 12.0}
    write_run(root / "default", Curriculum.constant({"turn_rate": 0.31, "obstacle_prob": 0.05},
                                                    BUDGET), 300.0, seed=1)
    write_run(root / "manual", setting.manual_curriculum(BUDGET), 500.0, seed=2)
    if bo:
        write_search(root)
        timings["search"] = 61.0
    if evaluation:
        write_eval(root, ("default", "manual", "bo") if bo else ("default", "manual"))
        timings["evaluation"] = 30.0
    (root / "study.json").write_text(json.dumps(
        {"config": StudyConfig(preset="smoke").to_dict(), "setting": "both", "timings": timings}))
    return root

