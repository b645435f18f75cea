"""What a study will run and about how long it will take, from a short measurement."""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from bocurriculum.config import StudyConfig
from bocurriculum.curriculum import get_setting
from bocurriculum.study.pipeline import default_curriculum


def measure_throughput(cfg: StudyConfig) -> dict[str, float]:
    """Seconds per agent timestep of training (rollout + update) and of evaluation stepping,
    measured with one real PPO rollout and update of this configuration."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

    from bocurriculum.curriculum import CurriculumSchedule
    from bocurriculum.study.pipeline import default_curriculum
    from bocurriculum.training.run import make_env

    torch.set_num_threads(cfg.train.torch_threads)
    schedule = CurriculumSchedule(default_curriculum(cfg))
    venv = VecMonitor(DummyVecEnv([lambda: make_env(cfg, schedule)] * cfg.train.n_envs))
    venv.seed(cfg.train.seed)
    policy = "CnnPolicy" if cfg.env.obs_type == "pixels" else "MlpPolicy"
    kwargs = {"net_arch": list(cfg.ppo.net_arch)} if policy == "MlpPolicy" else {}
    model = PPO(policy, venv, n_steps=cfg.ppo.n_steps, batch_size=cfg.ppo.batch_size,
                n_epochs=cfg.ppo.n_epochs, policy_kwargs=kwargs, seed=cfg.train.seed,
                device=cfg.train.device, verbose=0)
    n = cfg.ppo.n_steps * cfg.train.n_envs
    t0 = time.perf_counter()
    model.learn(n)
    train_s = (time.perf_counter() - t0) / n
    venv.reset()
    t0 = time.perf_counter()
    steps = 100
    for _ in range(steps):
        venv.step(np.stack([venv.action_space.sample() for _ in range(cfg.train.n_envs)]))
    env_s = (time.perf_counter() - t0) / (steps * cfg.train.n_envs)
    venv.close()
    return {"train_s_per_step": train_s, "env_s_per_step": env_s}


def estimate_seconds(cfg: StudyConfig, rates: dict[str, float]) -> dict[str, float]:
    """Wall-clock estimate of each step, from :func:`measure_throughput`'s rates."""
    cores = max(os.cpu_count() or 1, 1)
    par = max(1, min(cfg.search.parallel, cores))
    ep_steps = cfg.env.max_steps / cfg.env.frame_skip
    # Episodes of the validation runs inside training, stepped with the policy in the loop.
    eval_step = rates["env_s_per_step"] * 1.3
    n_val = cfg.train.episodes / cfg.train.eval_every + 1
    run = (cfg.total_timesteps * rates["train_s_per_step"]
           + n_val * cfg.train.eval_episodes * ep_steps * eval_step)
    n_seeds = cfg.search.seeds if cfg.search.objective == "mean_seeds" else 1
    trials = (cfg.search.n_warmup + cfg.search.n_trials) * n_seeds
    e = cfg.eval
    per_scheme = (2 + e.compare_stochastic) * e.test_episodes + 5 * e.bucket_episodes
    evaluation = 3 * per_scheme * ep_steps * eval_step / max(1, min(e.workers, cores))
    return {
        "training_run": run,
        "baselines": run * 2 / min(2, par),
        "search": run * np.ceil(trials / par),
        "evaluation": evaluation,
    }


def _fmt(seconds: float) -> str:
    return f"{seconds / 60:.0f} min" if seconds >= 90 else f"{seconds:.0f} s"


def describe_plan(cfg: StudyConfig, out: Path, measure: bool = True) -> str:
    """A few lines saying what will run, and how long it should take on this machine."""
    setting = get_setting(cfg.setting)
    s, e = cfg.search, cfg.eval
    lines = [
        f"study: setting '{cfg.setting}', preset '{cfg.preset}' -> {out}",
        (f"  each training run: {cfg.total_timesteps:,} timesteps (~{cfg.train.episodes} "
        f"episodes), {cfg.env.obs_type} observations, {cfg.train.n_envs} envs, "
        f"validation every {cfg.train.eval_every} episodes"),
        "  1. PPO-Default on ({turn_rate}, {obstacle_prob})".format(
            **default_curriculum(cfg).stages[0].params),
        (f"  2. manual curriculum, changepoints "
        f"{setting.manual_curriculum(cfg.train.episodes).changepoints}"),
        (f"  3. BO search: {s.n_warmup} warm-up + {s.n_trials} trials, {s.parallel} at once "
        f"({s.executor}), bounds {setting.scaled_bounds(cfg.train.episodes)}"),
        (f"  4. evaluation: 3 schemes x (easy, hard{', hard stochastic' if e.compare_stochastic else ''}"
        f": {e.test_episodes} episodes; 5 buckets x {e.bucket_episodes})"),
        "  5. report.md / report.html with tables and figures",
    ]
    if measure:
        rates = measure_throughput(cfg)
        est = estimate_seconds(cfg, rates)
        total = est["baselines"] + est["search"] + est["evaluation"]
        lines.append(
            f"  measured {1 / rates['train_s_per_step']:,.0f} training timesteps/s; estimate: "
            f"baselines {_fmt(est['baselines'])}, search {_fmt(est['search'])}, evaluation "
            f"{_fmt(est['evaluation'])}: about {_fmt(total)} in all (finished steps are reused)"
        )
    return "\n".join(lines)
