"""Acting with a trained SB3 model on batches of observations, in any process.

SB3 trains PPO with a Gaussian whose samples are clipped to the action bounds, so the agent
really acts with ``clip(N(mu, sigma))``. SB3's deterministic action ``clip(mu)`` is the median
of that, not its mean, and can drive very differently (e.g. never braking when ``mu_brake``
is below 0 but samples often brake). ``mode="mean"`` (the default) acts with the expected
clipped action, computed in closed form, which is how the agent was trained on average;
``"mode"`` is SB3's deterministic action and ``"stochastic"`` samples with a seeded
generator.
"""

from __future__ import annotations

import numpy as np
from scipy.special import ndtr

MODES = ("mean", "mode", "stochastic")


def expected_clipped(mu: np.ndarray, sigma: np.ndarray, low, high) -> np.ndarray:
    """``E[clip(X, low, high)]`` for ``X ~ N(mu, sigma^2)``, elementwise."""
    sigma = np.maximum(sigma, 1e-8)
    a = (low - mu) / sigma
    b = (high - mu) / sigma
    pdf_a = np.exp(-0.5 * a * a) / np.sqrt(2 * np.pi)
    pdf_b = np.exp(-0.5 * b * b) / np.sqrt(2 * np.pi)
    cdf_a, cdf_b = ndtr(a), ndtr(b)
    return low * cdf_a + high * (1 - cdf_b) + mu * (cdf_b - cdf_a) + sigma * (pdf_a - pdf_b)


class ModelPolicy:
    """Policy factory for :func:`bocurriculum.evaluation.evaluate` (picklable with a path).

    Args:
        path: a saved SB3 model (``.zip``), loaded in the process that runs the episodes.
        model: an in-memory model instead (same process only).
        mode: ``"mean"``, ``"mode"`` or ``"stochastic"``.
        seed: seed of the sampling generators (``"stochastic"``); each episode samples from
            its own generator, seeded by ``(seed, episode seed)``.
    """

    def __init__(self, path=None, model=None, mode: str = "mean", seed: int = 0):
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}; got {mode!r}")
        if (path is None) == (model is None):
            raise ValueError("give exactly one of path and model")
        self.path = None if path is None else str(path)
        self.model = model
        self.mode = mode
        self.seed = seed

    def __getstate__(self):
        if self.model is not None:
            raise TypeError("a ModelPolicy holding an in-memory model cannot be pickled; pass path")
        return self.__dict__

    def __call__(self, envs, seeds=None):
        import torch
        from stable_baselines3 import PPO

        model = self.model if self.model is not None else PPO.load(self.path, device="cpu")
        policy = model.policy
        space = model.action_space
        low, high = space.low.astype(np.float64), space.high.astype(np.float64)
        seeds = list(range(len(envs))) if seeds is None else list(seeds)
        rngs = [np.random.default_rng([self.seed, s]) for s in seeds]
        mode = self.mode

        def act(obs: np.ndarray, active: np.ndarray) -> np.ndarray:
            with torch.no_grad():
                obs_t, _ = policy.obs_to_tensor(obs)
                dist = policy.get_distribution(obs_t).distribution
                mu = dist.mean.cpu().numpy().astype(np.float64)
                sigma = dist.stddev.cpu().numpy().astype(np.float64)
            if mode == "mean":
                return expected_clipped(mu, sigma, low, high)
            if mode == "mode":
                return np.clip(mu, low, high)
            noise = np.stack([r.standard_normal(mu.shape[1]) for r in rngs])[: len(mu)]
            return np.clip(mu + sigma * noise, low, high)

        return act
