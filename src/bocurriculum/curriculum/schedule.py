"""Applying a curriculum to environments: a shared schedule and a Gymnasium wrapper.

All environments of one training run hold the same :class:`CurriculumSchedule`. Each wrapper
reports its finished episodes (and steps) to it and, at every reset, asks it for the
parameters in force, which it passes to the env through ``reset(options=...)``. Environments
stepped in one process (``DummyVecEnv``) therefore switch exactly at the changepoint: once
``t_i`` episodes have finished in total, every environment's next episode uses ``psi_i``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import gymnasium as gym

from bocurriculum.curriculum.core import Curriculum


@dataclass
class StageSwitch:
    """A logged stage change: stage ``stage`` took effect after ``episode`` episodes, at
    ``timestep`` agent timesteps."""

    stage: int
    episode: int
    timestep: int


@dataclass
class CurriculumSchedule:
    """The global counters of a training run and the stage they select."""

    curriculum: Curriculum
    episodes: int = 0
    timesteps: int = 0
    stage: int = 0
    switches: list[StageSwitch] = field(default_factory=list)

    def _count(self) -> int:
        return self.episodes if self.curriculum.unit == "episodes" else self.timesteps

    def current_params(self) -> dict[str, float]:
        """Parameters for an episode starting now; logs a switch when the stage changes."""
        stage = self.curriculum.stage_index(self._count())
        if stage != self.stage or not self.switches:
            self.switches.append(StageSwitch(stage, self.episodes, self.timesteps))
            self.stage = stage
        return dict(self.curriculum.stages[stage].params)

    def state_dict(self) -> dict:
        return {
            "episodes": self.episodes,
            "timesteps": self.timesteps,
            "stage": self.stage,
            "switches": [vars(s) for s in self.switches],
        }

    def load_state_dict(self, state: dict) -> None:
        self.episodes = int(state["episodes"])
        self.timesteps = int(state["timesteps"])
        self.stage = int(state["stage"])
        self.switches = [StageSwitch(**s) for s in state["switches"]]


class CurriculumWrapper(gym.Wrapper):
    """Resets its env with the schedule's current parameters and reports episodes to it.

    The parameters of the episode are added to ``info`` as ``stage``.
    """

    def __init__(self, env: gym.Env, schedule: CurriculumSchedule):
        super().__init__(env)
        self.schedule = schedule
        self._stage = 0

    def reset(self, *, seed=None, options=None):
        params = self.schedule.current_params()
        self._stage = self.schedule.stage
        obs, info = self.env.reset(seed=seed, options={**params, **(options or {})})
        info["stage"] = self._stage
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.schedule.timesteps += 1
        if terminated or truncated:
            self.schedule.episodes += 1
        info["stage"] = self._stage
        return obs, reward, terminated, truncated, info
