"""The stage-sampler interface and its registry (bocurriculum.curriculum.sampler)."""

import gymnasium as gym
import numpy as np
import pytest

from bocurriculum.curriculum import (
    SAMPLERS,
    SAMPLINGS,
    Curriculum,
    CurriculumSchedule,
    StageSampler,
    build_sampler,
    register_sampler,
    sampler_class,
)
from bocurriculum.curriculum.schedule import BoxSampler, SequenceSampler, UniformSampler
from bocurriculum.envs import ENV_ID
from bocurriculum.errors import ConfigError

STAGES = [{"turn_rate": 0.31, "obstacle_prob": 0.05}, {"turn_rate": 0.61, "obstacle_prob": 0.11}]


class Alternate(StageSampler):
    """Stage 0, 1, 0, 1, ... and every finished episode kept."""

    name = "test-alternate"

    def __init__(self, schedule, config=None, resumed=0):
        super().__init__(schedule, config, resumed)
        self.episodes = []

    def draw(self):
        stage = len(self.episodes) % len(self.curriculum.stages)
        return stage, dict(self.curriculum.stages[stage].params)

    def update(self, episode):
        self.episodes.append(episode)


@pytest.fixture
def alternate():
    register_sampler(Alternate)
    yield Alternate
    SAMPLERS.pop(Alternate.name)


def test_the_built_in_samplings_resolve_to_their_samplers():
    assert SAMPLINGS == ("sequence", "uniform", "box", "learning-progress", "plr")
    for name, cls in (("sequence", SequenceSampler), ("uniform", UniformSampler),
                      ("box", BoxSampler)):
        assert sampler_class(name) is cls and cls.name == name
        sampler = build_sampler(CurriculumSchedule(Curriculum.drawn(STAGES, 10, name)
                                                   if name != "sequence" else
                                                   Curriculum.constant(STAGES[0], 10)))
        assert type(sampler) is cls
    assert SequenceSampler.logs_changes and not UniformSampler.logs_changes


def test_syllabus_s_samplings_are_named_here_and_registered_by_the_training_layer(
        monkeypatch):
    """A curriculum may name them below the training layer, where their sampler is not
    registered yet (bocurriculum.training registers it: tests/training/test_samplers.py)."""
    monkeypatch.delitem(SAMPLERS, "plr", raising=False)
    cur = Curriculum.drawn(STAGES, 10, "plr")
    with pytest.raises(LookupError, match=r"registered by bocurriculum\.training\.syllabus"):
        build_sampler(CurriculumSchedule(cur))


def test_an_unknown_sampling_is_refused():
    with pytest.raises(ConfigError, match="sampling must be one of"):
        sampler_class("shuffle")
    with pytest.raises(ConfigError, match="sampling must be one of"):
        Curriculum.drawn(STAGES, 10, "test-alternate")


def test_a_registered_sampler_names_a_curriculum_and_drives_its_envs(alternate):
    cur = Curriculum.drawn(STAGES, 10, alternate.name)
    assert Curriculum.from_dict(cur.to_dict()) == cur
    schedule = CurriculumSchedule(cur)
    sampler = build_sampler(schedule)
    assert isinstance(sampler, Alternate) and sampler.callbacks() == [] and sampler.state() == {}
    env = sampler.wrap(gym.make(ENV_ID, obs_type="state", max_steps=5))
    seen = []
    for episode in range(4):
        _, info = env.reset(seed=episode)
        done, ret = False, 0.0
        while not done:
            _, reward, term, trunc, info = env.step(np.zeros(3, dtype=np.float32))
            ret += float(reward)
            done = term or trunc
        seen.append((info["stage"], info["psi"]["turn_rate"], ret))
    assert [s for s, _, _ in seen] == [0, 1, 0, 1]
    assert [k for _, k, _ in seen] == [0.31, 0.61, 0.31, 0.61]
    # update saw every finished episode, after the schedule counted it
    assert [(e.stage, e.ret, e.length) for e in sampler.episodes] == [
        (s, r, 5) for s, _, r in seen]
    assert schedule.episodes == 4 and schedule.timesteps == 20
    assert [s.stage for s in schedule.switches] == [0]  # logs_changes False: the first only
    env.close()


def test_registration_is_checked():
    with pytest.raises(TypeError, match="StageSampler subclass"):
        register_sampler(object)

    class Nameless(StageSampler):
        pass

    with pytest.raises(ValueError, match="needs a name"):
        register_sampler(Nameless)

    class Impostor(StageSampler):
        name = "uniform"

    with pytest.raises(ValueError, match="registered already"):
        register_sampler(Impostor)
    assert register_sampler(UniformSampler) is UniformSampler  # the same one again: fine
    with pytest.raises(NotImplementedError, match="draws no stage"):
        Nameless(CurriculumSchedule(Curriculum.constant(STAGES[0], 10))).draw()
