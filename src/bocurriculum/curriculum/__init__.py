"""Curricula: what they are (:mod:`.core`), the paper's settings (:mod:`.settings`) and how
they drive environments (:mod:`.schedule`). Knows nothing of Stable-Baselines3."""

from bocurriculum.curriculum.core import SAMPLINGS, Curriculum, Stage, check_params
from bocurriculum.curriculum.schedule import CurriculumSchedule, CurriculumWrapper, StageSwitch
from bocurriculum.curriculum.settings import DEFAULT_PARAMS, PAPER_EPISODES, SETTINGS, get_setting

__all__ = [
    "DEFAULT_PARAMS",
    "PAPER_EPISODES",
    "SAMPLINGS",
    "SETTINGS",
    "Curriculum",
    "CurriculumSchedule",
    "CurriculumWrapper",
    "Stage",
    "StageSwitch",
    "check_params",
    "get_setting",
]
