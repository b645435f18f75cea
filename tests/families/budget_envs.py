"""Families whose envs break a run's budget or ignore its curriculum, for test_budgets.py
(a module of its own: configs name its families by reference, ``budget_envs:NAME``)."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np

from bocurriculum.curriculum import Setting
from bocurriculum.evaluation import EvalSet, SettingSets
from bocurriculum.families import EnvFamily, Param


class Drift(gym.Env):
    """Steer a point to 0 against a drift ``level`` (reset options); the episode ends by
    itself only after ``ends_after`` steps (never, by default)."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
    action_space = gym.spaces.Box(-1, 1, (1,), np.float32)

    def __init__(self, ends_after: int | None = None, reads_level: bool = True):
        self.ends_after, self.reads_level = ends_after, reads_level
        self.level, self.t, self.x = 0.0, 0, 0.0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if self.reads_level:
            self.level = float((options or {}).get("level", 0.0))
        self.t, self.x = 0, float(self.np_random.uniform(-1, 1))
        return self._obs(), {}

    def _obs(self):
        return np.array([self.x, self.level], np.float32)

    def step(self, action):
        self.t += 1
        self.x += 0.1 * float(np.clip(action[0], -1, 1)) + 0.05 * self.level
        ended = self.ends_after is not None and self.t >= self.ends_after
        return self._obs(), -abs(self.x), ended, False, {}


_STAGES = ({"level": 0.0}, {"level": 0.5}, {"level": 1.0}, {"level": 1.5})

NEVER_ENDS = EnvFamily(
    name="drift", factory=Drift,
    params=(Param("level", 0.0, 2.0, 0.0, "the drift"),),
    settings={"s": Setting("s", _STAGES, (250, 500, 750), None,
                           ((150, 350), (400, 600), (650, 850)), (40.0, 40.0, 40.0), 2.0, 3e-4)},
    eval_sets={"easy": EvalSet("easy", ("level",), ((0.0,),)),
               "hard": EvalSet("hard", ("level",), ((1.0,), (1.5,))),
               "level1": EvalSet("level1", ("level",), ((0.5,),))},
    setting_sets={"s": SettingSets("easy", "hard", ("level1",))},
    default_setting="s", presets={"smoke": {"setting": "s"}},
)
#: Episodes ten times the smoke preset's nominal 50 steps, under the env's own limit.
TEN_TIMES_LONGER = dataclasses.replace(
    NEVER_ENDS, name="drift-long", time_limit="own",
    factory=lambda **kw: Drift(ends_after=500, **kw))
#: An env that never reads its parameter.
IGNORES_LEVEL = dataclasses.replace(
    NEVER_ENDS, name="drift-deaf", factory=lambda **kw: Drift(reads_level=False, **kw))
