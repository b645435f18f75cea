"""Curricula: what they are (:mod:`.core`), settings (:mod:`.settings`), their search spaces
(:mod:`.spaces`), how each episode's stage is picked (:mod:`.sampler`) and how they drive
environments (:mod:`.schedule`). Knows nothing of Stable-Baselines3 or of any particular
environment."""

from bocurriculum.curriculum.core import Curriculum, Stage, check_params
from bocurriculum.curriculum.sampler import (
    SAMPLERS,
    SAMPLINGS,
    CurriculumWrapper,
    Episode,
    StageSampler,
    build_sampler,
    register_sampler,
    sampler_class,
)
from bocurriculum.curriculum.schedule import CurriculumSchedule, StageSwitch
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
    "SAMPLERS",
    "SAMPLINGS",
    "SPACES",
    "ChangepointSpace",
    "Curriculum",
    "CurriculumSchedule",
    "CurriculumWrapper",
    "Episode",
    "FractionsSpace",
    "SearchSpace",
    "Setting",
    "Stage",
    "StageSampler",
    "StageSwitch",
    "build_sampler",
    "check_params",
    "register_sampler",
    "sampler_class",
    "search_space",
]
