"""The config's env section reaches the envs the package builds from it: the family's
constructor options (training envs and evaluation envs alike), not only envs built by hand."""

import pytest

from bocurriculum.config import load_config
from bocurriculum.curriculum import Curriculum, CurriculumSchedule
from bocurriculum.families import get_setting
from bocurriculum.training.run import make_env


@pytest.mark.parametrize("solid", [False, True])
def test_solid_obstacles_reach_the_training_and_evaluation_envs(solid):
    cfg = load_config("smoke", overrides={"env": {"solid_obstacles": solid, "max_steps": 150}})
    kwargs = cfg.env.kwargs()
    assert kwargs["solid_obstacles"] is solid and kwargs["max_steps"] == 150
    cur = Curriculum.constant(get_setting("both").stages[0], cfg.train.episodes)
    env = make_env(cfg, CurriculumSchedule(cur))  # the training env stack
    try:
        assert env.unwrapped.solid_obstacles is solid and env.unwrapped.max_steps == 150
    finally:
        env.close()
    evaluation = cfg.family.make(dict(get_setting("both").stages[0]), kwargs)  # as tests do
    try:
        assert evaluation.unwrapped.solid_obstacles is solid
    finally:
        evaluation.close()
