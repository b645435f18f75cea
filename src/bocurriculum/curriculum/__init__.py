"""Curricula: what they are (:mod:`.core`), settings and their search spaces
(:mod:`.settings`) and how they drive environments (:mod:`.schedule`). Knows nothing of
Stable-Baselines3 or of any particular environment."""

from bocurriculum.curriculum.core import SAMPLINGS, Curriculum, Stage, check_params
from bocurriculum.curriculum.schedule import CurriculumSchedule, CurriculumWrapper, StageSwitch
from bocurriculum.curriculum.settings import PAPER_EPISODES, Setting

__all__ = [
    "PAPER_EPISODES",
    "SAMPLINGS",
    "Curriculum",
    "CurriculumSchedule",
    "CurriculumWrapper",
    "Setting",
    "Stage",
    "StageSwitch",
    "check_params",
]
