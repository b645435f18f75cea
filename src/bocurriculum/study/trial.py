"""One run of a search trial: train PPO with the curriculum of a changepoint vector and one
training seed, and score it.

This is the only place where the search meets RL: :class:`CurriculumTrial` is the picklable
``objective(point, trial_id, seed, attempt)`` handed to
:func:`bocurriculum.search.loop.run_search` (and to the confirmation). Each run trains in
``SEARCH/trials/trial_NNN/seed_SS``; an interrupted attempt resumes from the checkpoints there.

Scores only ever see validation episodes (:func:`validation_specs` refuses anything else):
test seeds never reach the search, the selection or the confirmation.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bocurriculum.artefacts import StudyLayout

# FINAL_EVAL_OFFSET: validation episodes of the final-evaluation objective, an offset that
# never meets the periodic validation episodes (offset 0; config bounds eval_episodes).
from bocurriculum.config import FINAL_EVAL_OFFSET, Score, StudyConfig, from_dict
from bocurriculum.evaluation import EpisodeSpec, EvalSet, episode_specs, evaluate, summarize
from bocurriculum.evaluation.sets import SPLIT_SIZE, VALIDATION_SEED_BASE
from bocurriculum.executors.files import shipped_files
from bocurriculum.study.schemes import curriculum_lr
from bocurriculum.training import ModelPolicy, TrainResult, train


def model_file(cfg: StudyConfig) -> str:
    """The model file that is scored and tested (one rule for both: ``eval.model``)."""
    return f"model_{cfg.eval.model}.zip"


def objective_from(result: TrainResult, kind: str, k: int, score: Score | None = None
                   ) -> float:
    """The periodic-validation objectives: ``max_last`` or ``mean_last`` of the last ``k``
    validations' ``score`` (default: the return), oriented (:meth:`Score.oriented`: the
    search maximises it)."""
    score = score or Score()
    last = [score.oriented(v) for v in result.validation_scores(score.key)[-k:]]
    if not last:
        raise RuntimeError(f"{result.run_dir}: no validation evaluations to score")
    return float(np.max(last) if kind == "max_last" else np.mean(last))


def validation_specs(eval_set: EvalSet, n: int, offset: int) -> list[EpisodeSpec]:
    """Validation episodes for scoring, with a guard: a spec outside the validation seeds
    (a test seed, say) raises instead of reaching model selection."""
    specs = episode_specs(eval_set, n, "validation", offset)
    check_validation_only(specs)
    return specs


def check_validation_only(specs: list[EpisodeSpec]) -> None:
    """Raises ``ValueError`` if any episode is not on a validation seed."""
    bad = [s.seed for s in specs
           if not VALIDATION_SEED_BASE <= s.seed < VALIDATION_SEED_BASE + SPLIT_SIZE]
    if bad:
        raise ValueError(
            f"selection and confirmation may only score validation episodes (seeds in "
            f"[{VALIDATION_SEED_BASE}, {VALIDATION_SEED_BASE + SPLIT_SIZE})); got seeds {bad[:5]}"
        )


def score_run(cfg: StudyConfig, result: TrainResult, run_dir: Path) -> float:
    """The search objective of one finished training run (validation episodes only): its
    score (``study.score``), negated when the score is minimised."""
    s, score = cfg.search, cfg.score
    if s.objective == "final_eval":
        family = cfg.family
        specs = validation_specs(family.eval_set(family.sets_of(cfg.setting).hard),
                                 s.final_eval_episodes, FINAL_EVAL_OFFSET)
        policy = ModelPolicy(path=run_dir / model_file(cfg), mode=cfg.eval.policy_mode)
        results = evaluate(specs, policy, cfg.env.kwargs(), family)
        return score.oriented(summarize(results, family)[score.key])
    return objective_from(result, s.objective, s.objective_k, score)


@dataclass(frozen=True)
class CurriculumTrial:
    """The BO objective. ``config`` is ``StudyConfig.to_dict()`` (plain data, picklable)."""

    config: dict
    search_dir: str

    @property
    def layout(self) -> StudyLayout:
        """The layout of the study whose search directory is ``search_dir``."""
        return StudyLayout(Path(self.search_dir).parent)

    def trial_dir(self, trial_id: int) -> Path:
        return self.layout.trial_dir(trial_id)

    def run_dir(self, trial_id: int, seed: int) -> Path:
        return self.layout.trial_run_dir(trial_id, seed)

    def __call__(self, point: list[int], trial_id: int, seed: int, attempt: int) -> dict:
        cfg = from_dict(self.config)
        curriculum = cfg.search_space.curriculum(point)
        run_dir = self.run_dir(trial_id, seed)
        result = train(cfg, curriculum, run_dir, learning_rate=curriculum_lr(cfg),
                       scheme=f"bo-trial-{trial_id}", seed=seed, progress=False,
                       prefixes=self.layout.prefixes)
        value = score_run(cfg, result, run_dir)
        # The directories computed here, not the ones stored in a summary: a study resumed
        # from another working directory stores other (equivalent) strings.
        root = Path(self.search_dir)
        run = run_dir.relative_to(root)
        return {
            "objective": value,
            "validation": result.validation_means(),
            "wall_seconds": result.wall_seconds,
            "fingerprint": result.fingerprint,
            # Paths relative to the search directory: valid on the driver and on workers.
            "artefacts": {"run_dir": str(run), "model": str(run / model_file(cfg))},
            # The results themselves travel back, for drivers on another machine.
            "files": shipped_files(run_dir, root),
        }
