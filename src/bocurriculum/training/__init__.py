"""One PPO (Stable-Baselines3) training run under a curriculum -> :class:`TrainResult`."""

from bocurriculum.training import syllabus as _syllabus  # noqa: F401 - registers its samplers
from bocurriculum.training.policy import ModelPolicy, expected_clipped
from bocurriculum.training.run import TrainResult, make_env, train

__all__ = ["ModelPolicy", "TrainResult", "expected_clipped", "make_env", "train"]
