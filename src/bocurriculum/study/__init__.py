"""The paper's study end to end: baselines, BO search, evaluation, report."""

from bocurriculum.study.pipeline import Study, run_study
from bocurriculum.study.trial import CurriculumTrial

__all__ = ["CurriculumTrial", "Study", "run_study"]
