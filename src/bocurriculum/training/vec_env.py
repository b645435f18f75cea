"""The vector env of a training run: SB3's ``DummyVecEnv`` without its per-step deep
copies.

``DummyVecEnv.step_wait`` deep-copies the list of info dicts on every step, so that an env that
later mutates a dict it returned cannot change what the learner saw. Our envs return a fresh
dict (and a fresh observation array) on every step and never touch it again, so a shallow copy
of each dict gives the learner the same values; the deep copy cost about 5% of a quick-preset
training run (``benchmarks/bench_training.py``). It also deep-copies its observation buffer (a
dict of arrays) for every step and reset; a copy of each array is the same. Everything else,
including the order of steps, resets and the final-observation bookkeeping, is
``DummyVecEnv``'s.
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv
from stable_baselines3.common.vec_env.util import dict_to_obs


class LockstepVecEnv(DummyVecEnv):
    """``DummyVecEnv`` with a shallow copy of the step infos (see the module docstring)."""

    def step_wait(self):
        for i, env in enumerate(self.envs):
            obs, self.buf_rews[i], terminated, truncated, info = env.step(self.actions[i])
            self.buf_dones[i] = terminated or truncated
            info["TimeLimit.truncated"] = truncated and not terminated
            if self.buf_dones[i]:  # keep the final observation, then start the next episode
                info["terminal_observation"] = obs
                obs, self.reset_infos[i] = env.reset()
            self.buf_infos[i] = info
            self._save_obs(i, obs)
        return (self._obs_from_buf(), np.copy(self.buf_rews), np.copy(self.buf_dones),
                [dict(info) for info in self.buf_infos])

    def _obs_from_buf(self):
        return dict_to_obs(self.observation_space, {k: v.copy() for k, v in self.buf_obs.items()})
