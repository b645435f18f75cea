"""A small synthetic study directory (plausible fake numbers, real file formats, the layout
``bocurriculum.study.pipeline`` writes).

Layout::

    study.json
    runs/{scheme}/seed_SS/              final-comparison training runs, FINAL seeds each
    search/journal.sqlite               warm-up, BO (one failed) and confirmation trials
    search/best.json, posterior.npz     the confirmed pick
    eval/{scheme}/seed_SS/{label}.csv   per-episode test results, the same test episodes for
                                        every (scheme, seed)
    eval/summary.json                   {scheme: {seed: {label: summary}}}

The per-seed *run levels* (:data:`LEVELS`) decide the run-level comparison over training
seeds: ``"separated"`` puts every BO seed clearly above every manual and default seed (the
verdicts are "higher"); ``"overlapping"`` gives all three schemes the same spread of seeds
(the verdicts are "not resolved"). In both the first seed's networks are ordered
BO > manual > default by clear margins, so the one-network paired table and the ordering
statement hold either way.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from bocurriculum.config import load_config
from bocurriculum.curriculum import Curriculum
from bocurriculum.evaluation.metrics import EpisodeResult, summarize, write_csv
from bocurriculum.evaluation.sets import episode_specs
from bocurriculum.families import get_setting
from bocurriculum.families.carracing import FAMILY as CR
from bocurriculum.families.carracing import episode_result
from bocurriculum.search.journal import Journal
from bocurriculum.training.run import EPISODE_FIELDS, EVAL_FIELDS

CONFIG = load_config("smoke", overrides={"eval": {"seeds": 3}})
PLAN = CONFIG.seed_plan()
FINAL = PLAN.final  # (3, 4, 5)
BUDGET = 120
N_TEST = 40
N_BUCKET = 12
EVAL_EVERY = 10
# file label -> evaluation set, as the pipeline names them (setting "both")
SETS = {"easy": "easy", "hard": "hard", "hard_stochastic": "hard",
        **{f"bucket{i}": f"bucket{i}" for i in range(1, 6)}}
# Mean test return of each final seed's agent (before per-episode difficulty and noise), in
# FINAL seed order. The first seed is ordered bo > manual > default in both layouts.
LEVELS = {
    "separated": {"default": (300.0, 310.0, 290.0), "manual": (450.0, 440.0, 460.0),
                  "bo": (650.0, 640.0, 660.0)},
    "overlapping": {"default": (300.0, 700.0, 500.0), "manual": (450.0, 320.0, 690.0),
                    "bo": (650.0, 310.0, 520.0)},
}
BEST_POINT = (21, 50, 92)
TRIALS = [  # (phase, point, {seed: value or None for a failed run})
    ("warmup", (19, 40, 88), {PLAN.first[0]: 300.0, PLAN.first[1]: 320.0}),
    ("warmup", (24, 48, 95), {PLAN.search[0]: 355.0}),
    ("bo", BEST_POINT, {PLAN.search[0]: 402.0}),
    ("bo", (20, 45, 90), {PLAN.search[0]: None}),  # trial 4 fails
    ("bo", (26, 52, 99), {PLAN.search[0]: 371.0}),
    ("confirm", BEST_POINT, {PLAN.confirm[0]: 395.0}),  # trial 6: the pick
    ("confirm", (26, 52, 99), {PLAN.confirm[0]: 360.0}),
]
BEST_TRIAL = 6


def scheme_curriculum(scheme: str) -> Curriculum:
    setting = get_setting("both")
    if scheme == "default":
        return Curriculum.constant({"turn_rate": 0.31, "obstacle_prob": 0.05}, BUDGET)
    if scheme == "manual":
        return setting.manual_curriculum(BUDGET)
    return setting.curriculum(BEST_POINT, BUDGET)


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
        for k, e in enumerate(range(EVAL_EVERY, BUDGET + 1, EVAL_EVERY)):
            row = {"evaluation": k, "episode": e, "timestep": 50 * e,
                   "return_mean": round(level * e / BUDGET + rng.normal(0, 30), 2),
                   "return_std": 60.0, "tiles_visited": 100, "collisions": 1, "lap_rate": 0.0}
            w.writerow(row)
            evals.append(row)
    (run_dir / "summary.json").write_text(json.dumps({
        "run_dir": str(run_dir), "scheme": run_dir.parent.name, "curriculum": curriculum.to_dict(),
        "learning_rate": 3e-4, "seed": seed, "timesteps": 50 * BUDGET, "episodes": BUDGET,
        "wall_seconds": 12.5, "final_model": "", "best_model": "",
        "best_validation": max(r["return_mean"] for r in evals), "evaluations": evals,
        "switches": [], "resumed": 0}))


def write_runs(root: Path, schemes, layout: str) -> None:
    for scheme in schemes:
        for k, seed in enumerate(FINAL):
            write_run(root / "runs" / scheme / f"seed_{seed:02d}", scheme_curriculum(scheme),
                      LEVELS[layout][scheme][k], seed=100 * k + len(scheme))


def episode_results(specs, returns, rng) -> list[EpisodeResult]:
    return [
        episode_result(seed=s.seed, turn_rate=s.turn_rate, obstacle_prob=s.obstacle_prob,
                      episode_return=float(r), length=1000, steps=1000,
                      tiles_visited=int(150 + r / 5), tiles_total=300, obstacles=12,
                      collisions=int(rng.integers(0, 3)), grass_steps=int(rng.integers(0, 300)),
                      lap_complete=bool(r > 600))
        for s, r in zip(specs, returns)
    ]


def write_eval(root: Path, schemes=("default", "manual", "bo"), layout: str = "separated"
               ) -> None:
    rng = np.random.default_rng(7)
    summary: dict = {}
    for name, set_name in SETS.items():
        specs = episode_specs(CR.eval_set(set_name), N_BUCKET if name.startswith("bucket") else N_TEST)
        base = rng.normal(0, 120, size=len(specs))  # per-episode difficulty, shared: paired
        for scheme in schemes:
            for k, seed in enumerate(FINAL):
                rets = base + LEVELS[layout][scheme][k] + rng.normal(0, 40, size=len(specs))
                results = episode_results(specs, rets, rng)
                write_csv(results, root / "eval" / scheme / f"seed_{seed:02d}" / f"{name}.csv")
                mode = "stochastic" if name.endswith("stochastic") else "mean"
                summary.setdefault(scheme, {}).setdefault(str(seed), {})[name] = {
                    "set": set_name, "mode": mode, **summarize(results, CR)}
    (root / "eval" / "summary.json").write_text(json.dumps(summary))


def write_search(root: Path) -> None:
    setting = get_setting("both")
    search = root / "search"
    with Journal(search / "journal.sqlite") as journal:
        for phase, point, values in TRIALS:
            tid = journal.add_trial(phase, point, list(values))
            for seed, value in values.items():
                journal.mark_running(tid, seed)
                if value is None:
                    journal.record_failure(tid, seed, "worker died: out of memory",
                                           max_retries=0)
                else:
                    run = f"trials/trial_{tid:03d}/seed_{seed:02d}"
                    journal.mark_done(tid, seed, value, {"validation": [value - 10, value]},
                                      {"run_dir": run, "model": f"{run}/model_final.zip"})
        trials = {t.id: t for t in journal.trials()}
    ranked = [{"trial": i, "point": list(trials[i].point), "posterior_mean": m,
               "mean": trials[i].objective, "stderr": trials[i].stderr}
              for i, m in ((3, 398.0), (5, 377.0), (2, 350.0), (1, 318.0))]
    confirmed = [{"trial": t.id, "point": list(t.point), "mean": t.objective,
                  "stderr": t.stderr, "values": list(t.values), "status": t.status}
                 for t in trials.values() if t.phase == "confirm"]
    best = trials[BEST_TRIAL]
    (search / "best.json").write_text(json.dumps({
        "trial": best.id, "point": list(best.point), "objective": best.objective,
        "stderr": best.stderr, "phase": best.phase, "recommended": ranked[0], "ranked": ranked,
        "confirmed": confirmed,
        "rule": "best confirmed mean among the top 2 by GP posterior mean"}))
    # posterior.npz exactly as bocurriculum.study.pipeline writes it (keys grid_ij_i, grid_ij_j)
    bounds = setting.scaled_bounds(BUDGET)
    done = [t for t in trials.values() if t.status == "done" and t.phase != "confirm"]
    arrays = {"X": np.array([t.point for t in done], float),
              "y": np.array([t.objective for t in done]),
              "bounds": np.array(bounds, float), "noise_var": np.full(len(done), 1e-3)}
    for i, j in ((0, 1), (0, 2), (1, 2)):
        gi, gj = np.linspace(*bounds[i], 15), np.linspace(*bounds[j], 15)
        a, b = np.meshgrid(gi, gj, indexing="ij")
        arrays[f"mean_{i}{j}"] = 400 - 0.5 * (a - gi.mean()) ** 2 - 0.2 * (b - gj.mean()) ** 2
        arrays[f"std_{i}{j}"] = 20 + 0.1 * np.abs(a - b)
        arrays[f"grid_{i}{j}_i"], arrays[f"grid_{i}{j}_j"] = gi, gj
    np.savez(search / "posterior.npz", **arrays)


def make_study(root: Path, *, bo: bool = True, evaluation: bool = True,
               layout: str = "separated") -> Path:
    """Writes a synthetic study to ``root``; ``bo=False`` leaves out the search and the BO
    runs and results; ``layout`` picks the per-seed run levels (:data:`LEVELS`)."""
    root.mkdir(parents=True, exist_ok=True)
    schemes = ("default", "manual", "bo") if bo else ("default", "manual")
    write_runs(root, ("default", "manual"), layout)
    timings = {"baselines": 23.0}
    if bo:
        write_search(root)
        write_runs(root, ("bo",), layout)
        timings.update({"search": 61.0, "confirmation": 20.0, "bo runs": 12.0})
    if evaluation:
        write_eval(root, schemes, layout)
        timings["evaluation"] = 30.0
    (root / "study.json").write_text(json.dumps(
        {"config": CONFIG.to_dict(), "setting": "both", "timings": timings}))
    return root
