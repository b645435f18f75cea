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


def plan_counts(cfg: StudyConfig) -> dict[str, int]:
    """Training runs and test episodes of each step of a study."""
    plan, s, e = cfg.seed_plan(), cfg.search, cfg.eval
    n_final = len(plan.final)
    per_model = (2 + e.compare_stochastic) * e.test_episodes + 5 * e.bucket_episodes
    return {
        "baseline_runs": 2 * n_final,
        "search_runs": len(plan.first) + (s.n_warmup - 1 + s.n_trials) * len(plan.search),
        "confirm_runs": s.confirm_top * len(plan.confirm),
        "bo_runs": n_final,
        "test_episodes": 3 * n_final * per_model,
    }


def estimate_seconds(cfg: StudyConfig, rates: dict[str, float]) -> dict[str, float]:
    """Wall-clock estimate of each step, from :func:`measure_throughput`'s rates."""
    cores = max(os.cpu_count() or 1, 1)
    par = max(1, min(cfg.search.parallel, cores))
    ep_steps = cfg.env.max_steps / cfg.env.frame_skip
    # Episodes of the validation runs inside training, stepped with the policy in the loop.
    eval_step = rates["env_s_per_step"] * 1.3
    n_val = cfg.train.episodes / cfg.train.eval_every + 1
    score = cfg.search.final_eval_episodes if cfg.search.objective == "final_eval" else 0
    run = (cfg.total_timesteps * rates["train_s_per_step"]
           + (n_val * cfg.train.eval_episodes + score) * ep_steps * eval_step)
    n = plan_counts(cfg)
    # The search waits for earlier trials (batch): about batch * seeds runs can be in flight.
    search_par = max(1, min(par, cfg.search.batch * cfg.search.seeds))
    evaluation = n["test_episodes"] * ep_steps * eval_step / max(1, min(cfg.eval.workers, cores))
    return {
        "training_run": run,
        "baselines": run * np.ceil(n["baseline_runs"] / par),
        "search": run * np.ceil(n["search_runs"] / search_par),
        "confirmation": run * np.ceil(n["confirm_runs"] / par),
        "bo_runs": run * np.ceil(n["bo_runs"] / par),
        "evaluation": evaluation,
    }


def _fmt(seconds: float) -> str:
    return f"{seconds / 60:.0f} min" if seconds >= 90 else f"{seconds:.0f} s"


def describe_plan(cfg: StudyConfig, out: Path, measure: bool = True) -> str:
    """A few lines saying what will run, and how long it should take on this machine."""
    setting = get_setting(cfg.setting)
    s, e = cfg.search, cfg.eval
    p = cfg.seed_plan()
    n = plan_counts(cfg)
    lines = [
        f"study: setting '{cfg.setting}', preset '{cfg.preset}' -> {out}",
        (f"  each training run: {cfg.total_timesteps:,} timesteps (~{cfg.train.episodes} "
         f"episodes), {cfg.env.obs_type} observations, {cfg.train.n_envs} envs, "
         f"validation every {cfg.train.eval_every} episodes"),
        (f"  1. baselines: PPO-Default on ({{turn_rate}}, {{obstacle_prob}}) and the manual "
         f"curriculum {setting.manual_curriculum(cfg.train.episodes).changepoints}, "
         f"{len(p.final)} seeds each {list(p.final)}").format(
            **default_curriculum(cfg).stages[0].params),
        (f"  2. BO search: {s.n_warmup} warm-up + {s.n_trials} trials x {len(p.search)} seeds "
         f"{list(p.search)} (first warm-up trial: {len(p.first)} seeds), batch {s.batch}, "
         f"objective {s.objective}; bounds {setting.scaled_bounds(cfg.train.episodes)}"),
        (f"  3. confirmation: top {s.confirm_top} by GP posterior mean x {len(p.confirm)} fresh "
         f"seeds {list(p.confirm)}, validation episodes only"),
        f"  4. BO curriculum: {len(p.final)} fresh seeds {list(p.final)}",
        (f"  5. test: 3 schemes x {len(p.final)} seeds x (easy, hard"
         f"{', hard stochastic' if e.compare_stochastic else ''}: {e.test_episodes} episodes; "
         f"5 levels x {e.bucket_episodes}), model_{e.model}"),
        (f"  6. report: run-level statistics (rliable) over the {len(p.final)} seeds; "
         f"{n['baseline_runs'] + n['search_runs'] + n['confirm_runs'] + n['bo_runs']} "
         f"training runs in all, {s.parallel} at once ({s.executor})"),
    ]
    if measure:
        rates = measure_throughput(cfg)
        est = estimate_seconds(cfg, rates)
        total = sum(v for k, v in est.items() if k != "training_run")
        lines.append(
            f"  measured {1 / rates['train_s_per_step']:,.0f} training timesteps/s; estimate: "
            f"one run {_fmt(est['training_run'])}; baselines {_fmt(est['baselines'])}, search "
            f"{_fmt(est['search'])}, confirmation {_fmt(est['confirmation'])}, BO runs "
            f"{_fmt(est['bo_runs'])}, evaluation {_fmt(est['evaluation'])}: about "
            f"{_fmt(total)} in all (finished steps are reused)"
        )
    return "\n".join(lines)
