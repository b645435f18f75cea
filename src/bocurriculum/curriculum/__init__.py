"""Curricula: what they are (:mod:`.core`), settings (:mod:`.settings`), their search spaces
(:mod:`.spaces`) and how they drive environments (:mod:`.schedule`). Knows nothing of
Stable-Baselines3 or of any particular environment."""

from bocurriculum.curriculum.core import SAMPLINGS, Curriculum, Stage, check_params
from bocurriculum.curriculum.schedule import CurriculumSchedule, CurriculumWrapper, StageSwitch
from bocurriculum.curriculum.settings import PAPER_EPISODES, Setting
from bocurriculum.curriculum.spaces import (
    SPACES,
    ChangepointSpace,
    FractionsSpace,
    SearchSpace,
    search_space,
)

__all__ = [
    "PAPER_EPISODES",
    "SAMPLINGS",
    "SPACES",
    "ChangepointSpace",
    "Curriculum",
    "CurriculumSchedule",
    "CurriculumWrapper",
    "FractionsSpace",
    "SearchSpace",
    "Setting",
    "Stage",
    "StageSwitch",
    "check_params",
    "search_space",
]
