"""Bring your own environment, ranked by its own success metric: a corridor whose goal moves
farther away and whose floor grows slippery, stage by stage.

The env is this file's own (no Gymnasium id): a walker on a line of cells starts at cell 0
and must reach the goal at cell ``goal``; each step it moves left or right, and with
probability ``slip`` it moves the other way. The reward is sparse (+1 at the goal, -0.01 a
step), so a long corridor is hard to learn from scratch: the kind of task a curriculum is
for. Both parameters arrive at every reset, as ``reset(options={"goal": ..., "slip":
...})`` (``apply="reset"``).

What the study compares is not the return but the share of episodes that reach the goal:
the family's presets set ``[study] score = "success_rate"``, the summary column of the
``reached`` metric, so the search maximises the validation success rate and the final
comparison ranks and compares the schemes by the test success rate. Run a seconds-long
study with it from the repository root::

    bocurriculum run --family examples/corridor_family.py:FAMILY --preset smoke --out runs/corridor

and a real one with ``--preset quick`` (300 nominal episodes of 60 steps per run; 2 min 39 s
on 2 cores, where every scheme reached the goal in every test episode: docs/results.md). ``--set study.score=return`` ranks by the return instead;
``--set study.score=steps --set study.score_direction=minimize`` by the episode length,
shorter being better.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from bocurriculum.curriculum import Setting
from bocurriculum.evaluation import EvalSet, SettingSets, grid
from bocurriculum.families import EnvFamily, Metric, Param

NAMES = ("goal", "slip")
MAX_LENGTH = 24


class SlipperyCorridor(gym.Env):
    """Walk right to the goal ``goal`` cells away; a move goes the wrong way with
    probability ``slip``.

    Observation: ``[position, goal - position] / MAX_LENGTH``. Actions: 0 (left), 1 (right);
    the walker cannot leave cell 0 to the left. Reward: -0.01 a step, +1 on reaching the
    goal, which ends the episode (terminated). No time limit of its own: the package ends
    an episode after the nominal ``env.max_steps`` steps (``time_limit="package"``). The
    last ``info`` says whether the goal was reached and after how many steps."""

    def __init__(self, render_mode=None):
        self.render_mode = render_mode
        self.observation_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.action_space = gym.spaces.Discrete(2)
        self.goal, self.slip = 4, 0.0
        self.position = self.steps = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = sorted(set(options) - set(NAMES))
        if unknown:
            raise ValueError(f"unknown reset options {unknown}; this env takes {list(NAMES)}")
        self.goal = round(float(options.get("goal", self.goal)))
        self.slip = float(options.get("slip", self.slip))
        self.position = self.steps = 0
        return self._obs(), self._info()

    def step(self, action):
        move = 1 if int(action) == 1 else -1
        if self.np_random.random() < self.slip:
            move = -move
        self.position = max(0, self.position + move)
        self.steps += 1
        reached = self.position >= self.goal
        reward = (1.0 if reached else 0.0) - 0.01
        return self._obs(), reward, reached, False, self._info()

    def _obs(self):
        return np.array([self.position, self.goal - self.position],
                        dtype=np.float32) / MAX_LENGTH

    def _info(self):
        return {"reached": bool(self.position >= self.goal), "steps": int(self.steps)}


def make_corridor(**kwargs):
    """The env (``render_mode`` only, when asked: it draws no frames, ``renders=False``)."""
    return SlipperyCorridor(**kwargs)


def task_completion(info) -> float:
    """An episode's success so far, fed to Syllabus's learning-progress curriculum."""
    return float(info["reached"])


def _set(name, points, description=""):
    return EvalSet(name, NAMES, points, description)


GOALS = (4, 8, 12, 16, 20)
SLIPS = (0.0, 0.05, 0.1, 0.15, 0.2)

FAMILY = EnvFamily(
    name="corridor",
    description="a slippery corridor whose goal moves farther away, ranked by success rate",
    factory=make_corridor,
    apply="reset",
    params=(
        Param("goal", 2, MAX_LENGTH, 4, "cells from the start to the goal"),
        Param("slip", 0.0, 0.3, 0.0, "the chance that a move goes the wrong way"),
    ),
    settings={
        "walk": Setting(
            name="walk",
            stages=tuple({"goal": k, "slip": s} for k, s in zip(GOALS[:4], SLIPS[:4],
                                                                   strict=True)),
            manual=(250, 500, 750),  # changepoints for 1000 episodes, scaled to the budget
            paper_bo=None,
            bounds=((150, 350), (400, 600), (650, 850)),
            length_scales=(40.0, 40.0, 40.0),
            ucb_lambda=2.0,
            learning_rate=1e-3,
        ),
    },
    eval_sets={
        "easy": _set("easy", ((GOALS[0], SLIPS[0]),), "a short corridor, a dry floor"),
        "hard": _set("hard", grid(GOALS, SLIPS), "goal x slip grid, 5 x 5"),
        **{f"level{i + 1}": _set(f"level{i + 1}", ((GOALS[i], SLIPS[i]),),
                                 f"level {i + 1} of 5") for i in range(5)},
    },
    setting_sets={"walk": SettingSets("easy", "hard", tuple(f"level{i + 1}" for i in range(5)))},
    default_setting="walk",
    metrics=(
        Metric("reached", "bool", summary="success_rate"),
        Metric("steps", "int"),
    ),
    validation_metrics=("success_rate",),
    task_completion=task_completion,
    renders=False,
    # Every preset ranks by the success rate. The smoke preset's runs are seconds long;
    # quick, benchmark and gate take their study design with the PPO settings and the
    # budget below.
    presets={
        "smoke": {"setting": "walk", "env": {"frame_skip": 1, "max_steps": 30},
                  "study": {"score": "success_rate"}},
        **{name: {"study": {"score": "success_rate"}}
           for name in ("quick", "benchmark", "gate")},
    },
    ppo={"n_steps": 512, "batch_size": 64, "n_epochs": 4, "learning_rate": 1e-3,
         "curriculum_learning_rate": 1e-3, "ent_coef": 0.01, "gamma": 0.99,
         "net_arch": [32, 32]},
    budget={"env": {"frame_skip": 1, "max_steps": 60},
            "train": {"episodes": 300, "eval_every": 50, "checkpoint_every": 50}},
)
