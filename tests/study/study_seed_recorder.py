"""A search objective that records every episode it evaluates, for the pipeline tests.

:class:`RecordingTrial` is the study's :class:`~bocurriculum.study.trial.CurriculumTrial`
with the two places that run evaluation episodes wrapped, inside the worker process that
trains the run: ``bocurriculum.training.run.run_batch`` (periodic validation during
training, ``"train"``) and ``bocurriculum.evaluation.runner.run_batch`` (what
:func:`bocurriculum.evaluation.evaluate` runs, the ``final_eval`` score, ``"score"``).
Every batch goes to ``STUDY/recorded_episodes.jsonl`` (every attempt, killed ones too) and the
successful attempt returns its own list as the metric ``"episodes_evaluated"``, which the
search loop stores in the journal with the run.

Run as ``python -c "import sys; sys.path.insert(0, DIR); import study_seed_recorder as r;
r.main(OUT)"`` it runs the smoke study with this objective (the workers find this module on
the ``sys.path`` they inherit).
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path

from bocurriculum.study.trial import CurriculumTrial

LOG_NAME = "recorded_episodes.jsonl"


def log_path(study_dir: str | Path) -> Path:
    return Path(study_dir) / LOG_NAME


@dataclass(frozen=True)
class RecordingTrial(CurriculumTrial):
    def __call__(self, point, trial_id, seed, attempt):
        import bocurriculum.training.run as training
        from bocurriculum.evaluation import runner

        log = log_path(Path(self.search_dir).parent)
        seen: list[dict] = []

        def wrap(where, run_batch):
            def recording(specs, factory, env_kwargs, family):
                entry = {"trial": trial_id, "seed": seed, "attempt": attempt, "where": where,
                         "episodes": [int(s.seed) for s in specs]}
                seen.append(entry)
                with log.open("a") as f:
                    f.write(json.dumps(entry) + "\n")
                return run_batch(specs, factory, env_kwargs, family)

            return recording

        saved = runner.run_batch, training.run_batch
        runner.run_batch = wrap("score", saved[0])
        training.run_batch = wrap("train", saved[1])
        try:
            out = super().__call__(point, trial_id, seed, attempt)
        finally:
            runner.run_batch, training.run_batch = saved
        out["episodes_evaluated"] = seen
        return out


def main(out: str, schemes: list[str] | None = None) -> None:
    """The smoke study (with ``schemes``, default: the preset's) with :class:`RecordingTrial`
    as the search objective."""
    from bocurriculum.config import load_config
    from bocurriculum.study import pipeline, search_step

    search_step.CurriculumTrial = RecordingTrial  # the search step's trials
    overrides = {"study": {"schemes": schemes}} if schemes else None
    pipeline.run_study(load_config("smoke", overrides=overrides), out, progress=False)


if __name__ == "__main__":  # pragma: no cover
    main(sys.argv[1], sys.argv[2].split(",") if len(sys.argv) > 2 else None)
