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

import zipfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np
from scipy.special import ndtr

from bocurriculum.errors import ModelError

MODES = ("mean", "mode", "stochastic")
_FIX = "retrain it or point to another model file (e.g. RUN/model_final.zip)"


@contextmanager
def unchecked_distributions():
    """Within this block, ``torch.distributions`` skip their argument checks.

    SB3 builds a ``Normal`` for every rollout step and every policy call; by default torch
    checks its mean and scale (and each ``log_prob`` sample) against their constraints, which
    costs more than the ``Normal`` itself (about 45 of 85 us for a sample and its log-prob
    here). The checks only raise on NaN or non-positive scales; no finite value changes, so
    training and evaluation stay bit-identical. NaN weights are then no longer caught by
    torch: ``train`` checks the policy's weights before each rollout instead. The previous
    default is restored on exit. It sets a class attribute, so it is not thread-safe.
    """
    from torch.distributions import Distribution

    previous = Distribution._validate_args
    Distribution.set_default_validate_args(False)
    try:
        yield
    finally:
        Distribution.set_default_validate_args(previous)


def check_model_file(path) -> Path:
    """Check, without loading it, that ``path`` is a complete SB3 model zip: every member
    passes its checksum and ``data`` and ``policy.pth`` are there.

    Raises:
        ModelError: if ``path`` is missing, not a zip file, cut off, damaged, or a zip that is
            not an SB3 model; names the file and what to do.
    """
    path = Path(path)
    if not path.is_file():
        raise ModelError(f"model file {path} does not exist; {_FIX}")
    try:
        with zipfile.ZipFile(path) as archive:
            names = set(archive.namelist())
            bad = archive.testzip()  # CRC of every member: catches damaged bytes early
    except (zipfile.BadZipFile, OSError, EOFError) as err:
        raise ModelError(f"{path} is not a readable SB3 model (not a complete zip file: "
                         f"{err}); it may be cut off or damaged: {_FIX}") from err
    if bad is not None:
        raise ModelError(f"{path} is damaged (member {bad!r} fails its checksum); {_FIX}")
    missing = sorted({"data", "policy.pth"} - names)
    if missing:
        raise ModelError(f"{path} is not a complete SB3 model (no {' or '.join(missing)} in "
                         f"it); it may be cut off, damaged or another kind of zip: {_FIX}")
    return path


def load_model(path, device: str = "cpu"):
    """Load a saved SB3 PPO model, with a one-line error for a file that is not one.

    Raises:
        ModelError: if ``path`` is missing, not a zip file, cut off, damaged, or a zip that is
            not an SB3 model; names the file and what to do.
    """
    path = check_model_file(path)
    import pickle

    from stable_baselines3 import PPO

    try:
        return PPO.load(path, device=device)
    except (ValueError, KeyError, AssertionError, EOFError, RuntimeError, TypeError,
            pickle.UnpicklingError, zipfile.BadZipFile) as err:
        raise ModelError(f"{path} is not a readable SB3 PPO model ({type(err).__name__}: "
                         f"{err}); {_FIX}") from err


def _describe(shape) -> str:
    shape = tuple(int(v) for v in shape)
    if len(shape) == 1:
        return f"state-vector observations ({shape[0]} values, obs_type 'state')"
    if len(shape) == 3:
        return f"pixel observations ({'x'.join(map(str, shape))}, obs_type 'pixels')"
    return f"observations of shape {shape}"


def check_observation_space(model, env_space, model_name: str = "the model",
                            env_name: str = "evaluation") -> None:
    """Raise if ``model`` cannot act on observations of ``env_space`` (a state-vector model
    on a pixel env or the reverse, or another vector length).

    SB3 stores image spaces channel-first (``3x96x96``) for an env that gives ``96x96x3``;
    that pair matches.

    Raises:
        ModelError: naming both observation kinds and what to do.
    """
    m = tuple(model.observation_space.shape or ())
    e = tuple(env_space.shape or ())
    if m == e or (len(e) == 3 and m == (e[2], e[0], e[1])):
        return
    raise ModelError(
        f"{model_name} was trained on {_describe(m)}, but the env ({env_name}) gives "
        f"{_describe(e)}; "
        "evaluate it with the env settings it was trained with (keep the config.json of its "
        "run beside it, or pass the --preset it was trained with)"
    )


def _discrete_actor(policy, mode: str, rngs):
    """``act(obs, active)`` for a categorical policy: ``mean`` and ``mode`` take the most
    likely action; ``stochastic`` samples it with each episode's own generator."""
    import torch

    def act(obs: np.ndarray, active: np.ndarray) -> np.ndarray:
        with torch.no_grad(), unchecked_distributions():
            obs_t, _ = policy.obs_to_tensor(obs)
            probs = policy.get_distribution(obs_t).distribution.probs.cpu().numpy()
        probs = probs.astype(np.float64)
        if mode != "stochastic":
            return probs.argmax(axis=1)
        return np.array([int(min(np.searchsorted(np.cumsum(p), r.random() * p.sum()),
                                 len(p) - 1)) for p, r in zip(probs, rngs[: len(probs)])])

    return act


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

        model = self.model if self.model is not None else load_model(self.path)
        if envs:
            check_observation_space(model, envs[0].observation_space,
                                    self.path or "the model", "evaluation")
        policy = model.policy
        space = model.action_space
        seeds = list(range(len(envs))) if seeds is None else list(seeds)
        rngs = [np.random.default_rng([self.seed, s]) for s in seeds]
        mode = self.mode
        if not hasattr(space, "low"):  # discrete actions: the most likely one, or a sample
            return _discrete_actor(policy, mode, rngs)
        low, high = space.low.astype(np.float64), space.high.astype(np.float64)

        def act(obs: np.ndarray, active: np.ndarray) -> np.ndarray:
            with torch.no_grad(), unchecked_distributions():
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
