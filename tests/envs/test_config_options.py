"""The config's env section reaches the envs the package builds from it: the family's
constructor options (training envs and evaluation envs alike), not only envs built by hand;
a family's own options live in ``[env.options]``, checked against the family, and configs
written before that (``[env] solid_obstacles``) still load and keep their identity."""

import json

import pytest

from bocurriculum.config import from_dict, load_config
from bocurriculum.curriculum import Curriculum, CurriculumSchedule
from bocurriculum.errors import ConfigError
from bocurriculum.families import get_setting
from bocurriculum.training.run import make_env


@pytest.mark.parametrize("solid", [False, True])
def test_solid_obstacles_reach_the_training_and_evaluation_envs(solid):
    cfg = load_config("smoke", overrides={"env": {"options": {"solid_obstacles": solid},
                                                  "max_steps": 150}})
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


def test_a_family_s_options_are_its_own_and_checked_before_any_work(tmp_path):
    assert load_config("smoke").env.kwargs()["solid_obstacles"] is False  # its default
    with pytest.raises(ConfigError, match=r"env.options.bumpers: family 'carracing' has no "
                       r"option 'bumpers'; its options: \['solid_obstacles'\]"):
        load_config("smoke", overrides={"env": {"options": {"bumpers": True}}})
    with pytest.raises(ConfigError, match=r"env.options.solid_obstacles must be of the type "
                       r"of its default False \(bool\); got 1"):
        load_config("smoke", overrides={"env": {"options": {"solid_obstacles": 1}}})
    # a family that declares none has none
    lander = {"env": {"family": "lunar-lander", "options": {"solid_obstacles": True}}}
    with pytest.raises(ConfigError, match="family 'lunar-lander' has no option "
                       "'solid_obstacles'; its options: none"):
        load_config("smoke", overrides=lander)
    # the key of the versions before env.options, in a user's file: the fix in one line
    old = tmp_path / "old.toml"
    old.write_text("[env]\nsolid_obstacles = true\n")
    with pytest.raises(ConfigError, match=r"env.solid_obstacles \(in the --config file\) is "
                       r"now an option of the carracing family: write it under "
                       r"\[env.options\] \(solid_obstacles = true\)"):
        load_config("smoke", config_file=old)


@pytest.mark.parametrize("solid", [False, True])
def test_a_stored_config_from_before_env_options_loads_with_its_identity(solid):
    new = load_config("smoke", overrides={"env": {"options": {"solid_obstacles": solid}}})
    stored = json.loads(json.dumps(new.to_dict()))
    env = stored["env"]
    del env["options"]  # as versions before env.options wrote it
    env["solid_obstacles"] = solid
    old = from_dict(stored)
    assert old.env.kwargs()["solid_obstacles"] is solid
    assert old.identity() == new.identity()
    assert ("options" in json.dumps(new.identity())) is solid  # the default is left out
