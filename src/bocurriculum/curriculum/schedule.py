"""Applying a curriculum to environments: the run's shared schedule and the built-in
samplers (the Gymnasium wrapper that drives a sampler,
:class:`~bocurriculum.curriculum.sampler.CurriculumWrapper`, stands beside the interface).

All environments of one training run hold the same :class:`CurriculumSchedule`. Each wrapper
reports its finished episodes (and steps) to it and, at every reset, asks the run's sampler
for the parameters in force, which it passes to the env through ``reset(options=...)``. Environments
stepped in one process (``DummyVecEnv``) therefore switch exactly at the changepoint: once
``t_i`` episodes have finished in total, every environment's next episode uses ``psi_i``.

Which parameters an episode gets is the run's sampler's choice
(:class:`~bocurriculum.curriculum.sampler.StageSampler`); the built-in ones are here:
``sequence`` follows the changepoints; ``uniform`` and ``box`` (per-episode sampling, domain
randomization) draw every episode's parameters from the schedule's generator, seeded by the
training seed and saved with the schedule's state, so a run draws the same sequence however
it is resumed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from bocurriculum.curriculum.core import Curriculum
from bocurriculum.curriculum.sampler import StageSampler, register_sampler


@dataclass
class StageSwitch:
    """A logged stage change: stage ``stage`` took effect after ``episode`` episodes, at
    ``timestep`` agent timesteps."""

    stage: int
    episode: int
    timestep: int


# Stream of the per-episode draws, apart from every other use of the training seed.
_SAMPLING_STREAM = 0x5CED


@dataclass
class CurriculumSchedule:
    """The global counters of a training run and the stage they select.

    ``seed`` (the training seed) seeds :attr:`rng`, the generator of the per-episode draws of
    a ``uniform`` or ``box`` curriculum (saved with the schedule's state); a ``sequence``
    curriculum draws nothing. ``stage`` is the stage of the episode started last (-1 for a
    ``box`` draw, which is no stage). The run's sampler
    (:class:`~bocurriculum.curriculum.sampler.StageSampler`) picks the stages; the schedule
    counts.
    """

    curriculum: Curriculum
    episodes: int = 0
    timesteps: int = 0
    stage: int = 0
    switches: list[StageSwitch] = field(default_factory=list)
    seed: int = 0

    def __post_init__(self):
        self.rng = np.random.default_rng([_SAMPLING_STREAM, int(self.seed)])

    def count(self) -> int:
        """Episodes or timesteps done, by the curriculum's unit."""
        return self.episodes if self.curriculum.unit == "episodes" else self.timesteps

    def start_episode(self, stage: int, log_change: bool) -> None:
        """An episode on ``stage`` starts now: a switch is logged for the first episode and,
        with ``log_change``, whenever the stage changes."""
        if not self.switches or (log_change and stage != self.stage):
            self.switches.append(StageSwitch(stage, self.episodes, self.timesteps))
        self.stage = stage

    def state_dict(self) -> dict:
        return {
            "episodes": self.episodes,
            "timesteps": self.timesteps,
            "stage": self.stage,
            "switches": [vars(s) for s in self.switches],
            "rng": self.rng.bit_generator.state,
        }

    def load_state_dict(self, state: dict) -> None:
        self.episodes = int(state["episodes"])
        self.timesteps = int(state["timesteps"])
        self.stage = int(state["stage"])
        self.switches = [StageSwitch(**s) for s in state["switches"]]
        if "rng" in state:  # absent in checkpoints written before per-episode sampling
            self.rng.bit_generator.state = state["rng"]


@register_sampler
class SequenceSampler(StageSampler):
    """The stage in force at the changepoints (a curriculum proper); draws nothing."""

    name = "sequence"
    logs_changes = True

    def draw(self):
        stage = self.curriculum.stage_index(self.schedule.count())
        return stage, dict(self.curriculum.stages[stage].params)


@register_sampler
class UniformSampler(StageSampler):
    """A stage drawn uniformly every episode (domain randomization over the stages)."""

    name = "uniform"

    def draw(self):
        stage = int(self.schedule.rng.integers(len(self.curriculum.stages)))
        return stage, dict(self.curriculum.stages[stage].params)


@register_sampler
class BoxSampler(StageSampler):
    """Every parameter drawn uniformly between its smallest and largest value over the stages
    (domain randomization over their box), in the box's parameter order."""

    name = "box"

    def draw(self):
        rng = self.schedule.rng
        return -1, {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in self.curriculum.box().items()}
