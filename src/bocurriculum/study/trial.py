"""One BO trial: train PPO with the curriculum of a changepoint vector, return its objective.

This is the only place where the search meets RL: :class:`CurriculumTrial` is the picklable
``objective(point, trial_id, attempt)`` handed to :func:`bocurriculum.search.loop.run_search`.
Each trial trains in ``SEARCH/trials/trial_NNN`` (one subdirectory per seed for
``mean_seeds``); an interrupted attempt resumes from the checkpoints there.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bocurriculum.config import StudyConfig, from_dict
from bocurriculum.curriculum import get_setting
from bocurriculum.evaluation import SETTING_SETS, episode_specs, evaluate, summarize
from bocurriculum.training import ModelPolicy, TrainResult, train

# Validation episodes of the final-evaluation objective and of re-evaluations: offsets that
# never meet the periodic validation episodes (offset 0) nor each other.
FINAL_EVAL_OFFSET = 100_000
# What a trial sends back to the driver: enough to evaluate it and to report on it.
SHIPPED_FILES = ("model_best.zip", "model_final.zip", "summary.json", "config.json",
                 "curriculum.json", "episodes.csv", "evaluations.csv", "switches.json")
REEVAL_OFFSET = 200_000


def curriculum_lr(cfg: StudyConfig) -> float:
    return cfg.ppo.curriculum_learning_rate or get_setting(cfg.setting).learning_rate


def objective_from(result: TrainResult, kind: str, k: int) -> float:
    """The periodic-validation objectives: ``max_last`` or ``mean_last`` of the last ``k``."""
    last = result.validation_means()[-k:]
    if not last:
        raise RuntimeError(f"{result.run_dir}: no validation evaluations to score")
    return float(np.max(last) if kind in ("max_last", "mean_seeds") else np.mean(last))


@dataclass(frozen=True)
class CurriculumTrial:
    """The BO objective. ``config`` is ``StudyConfig.to_dict()`` (plain data, picklable)."""

    config: dict
    search_dir: str

    def trial_dir(self, trial_id: int) -> Path:
        return Path(self.search_dir) / "trials" / f"trial_{trial_id:03d}"

    def __call__(self, point: list[int], trial_id: int, attempt: int) -> dict:
        cfg = from_dict(self.config)
        s = cfg.search
        curriculum = get_setting(cfg.setting).curriculum(point, budget=cfg.train.episodes)
        seeds = [cfg.train.seed + i for i in range(s.seeds if s.objective == "mean_seeds" else 1)]
        results, run_dirs = [], []
        for seed in seeds:
            run_dir = self.trial_dir(trial_id)
            if len(seeds) > 1:
                run_dir = run_dir / f"seed{seed}"
            run_dirs.append(run_dir)
            results.append(train(cfg, curriculum, run_dir, learning_rate=curriculum_lr(cfg),
                                 scheme=f"bo-trial-{trial_id}", seed=seed, progress=False))
        if s.objective == "final_eval":
            specs = episode_specs(SETTING_SETS[cfg.setting].hard, s.final_eval_episodes,
                                  "validation", FINAL_EVAL_OFFSET)
            policy = ModelPolicy(path=run_dirs[0] / "model_final.zip", mode=cfg.eval.policy_mode)
            value = summarize(evaluate(specs, policy, cfg.env.kwargs()))["return_mean"]
        else:
            value = float(np.mean([objective_from(r, s.objective, s.objective_k) for r in results]))
        # The directories computed here, not the ones stored in a summary: a study resumed
        # from another working directory stores other (equivalent) strings.
        root = Path(self.search_dir)
        run = run_dirs[0].relative_to(root)
        files = {}  # the results themselves travel back, for drivers on another machine
        for d in run_dirs:
            for name in SHIPPED_FILES:
                path = d / name
                if path.exists():
                    files[str(path.relative_to(root))] = path.read_bytes()
        return {
            "objective": value,
            "validation": [r.validation_means() for r in results],
            "wall_seconds": sum(r.wall_seconds for r in results),
            # Paths relative to the search directory: valid on the driver and on workers.
            "artefacts": {"run_dir": str(run), "best_model": str(run / "model_best.zip"),
                          "final_model": str(run / "model_final.zip")},
            "files": files,
        }


@dataclass(frozen=True)
class Reevaluation:
    """Scores a finished trial's best model on fresh validation episodes (top-k re-check)."""

    config: dict
    episodes: int
    search_dir: str

    def __call__(self, trial) -> float:
        cfg = from_dict(self.config)
        specs = episode_specs(SETTING_SETS[cfg.setting].hard, self.episodes, "validation",
                              REEVAL_OFFSET)
        policy = ModelPolicy(path=Path(self.search_dir) / trial.artefacts["best_model"],
                             mode=cfg.eval.policy_mode)
        return summarize(evaluate(specs, policy, cfg.env.kwargs(), workers=cfg.eval.workers))[
            "return_mean"
        ]
