"""Budgets that mean what they say: the package's episode limit, curricula counted in
timesteps, and the checks that stop a study whose runs trained a fraction of their episodes
or whose schemes trained the same episodes (bocurriculum.study.checks)."""

from __future__ import annotations

import json

import gymnasium as gym
import pytest

from bocurriculum.config import load_config
from bocurriculum.errors import ConfigError
from bocurriculum.families import get_family
from bocurriculum.families.base import TIME_LIMIT_KEY
from bocurriculum.study.checks import check_runs
from bocurriculum.study.schemes import scheme_curriculum
from bocurriculum.training import train

ROOT_EXAMPLE = "examples/cartpole_family.py:FAMILY"


def _cfg(family: str, **train):
    return load_config("smoke", overrides={"env": {"family": family},
                                           **({"train": train} if train else {})})


def _steps_to_end(env) -> int:
    env.reset(seed=0, options={"level": 0.5})
    for t in range(1, 10_000):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            return t
    return -1


def test_the_package_ends_every_episode_at_the_nominal_length():
    cfg = _cfg("budget_envs:NEVER_ENDS")
    kwargs = cfg.env.kwargs()
    assert kwargs == {TIME_LIMIT_KEY: 50}  # smoke: max_steps 200 / frame_skip 4
    assert _steps_to_end(cfg.family.make(None, kwargs)) == 50
    own = _cfg("budget_envs:TEN_TIMES_LONGER")
    assert TIME_LIMIT_KEY not in own.env.kwargs()  # the env keeps its own limit
    assert _steps_to_end(own.family.make(None, own.env.kwargs())) == 500


def test_a_gymnasium_id_gets_the_nominal_length_as_its_limit():
    import dataclasses

    cfg = _cfg("budget_envs:NEVER_ENDS")
    by_id = dataclasses.replace(cfg.family, factory=None, env_id="Pendulum-v1")
    env = by_id.make(None, cfg.env.kwargs())  # Pendulum-v1 registers 200 steps
    assert env.spec.max_episode_steps == 50 and _steps_to_end(env) == 50
    own = dataclasses.replace(by_id, time_limit="own").make(None, {})
    assert own.spec.max_episode_steps == 200


def test_the_example_familys_cartpole_ends_at_the_smoke_presets_50_steps(monkeypatch):
    from pathlib import Path

    monkeypatch.chdir(Path(__file__).resolve().parents[2])
    cfg = _cfg(ROOT_EXAMPLE)
    env = cfg.family.make(None, cfg.env.kwargs())
    assert isinstance(env, gym.wrappers.TimeLimit) and env._max_episode_steps == 50


def test_carracing_and_the_lander_keep_their_own_limits():
    for name in ("carracing", "lunar-lander"):
        assert get_family(name).time_limit == "own"
        assert TIME_LIMIT_KEY not in load_config("smoke", overrides={
            "env": {"family": name}}).env.kwargs()
    with pytest.raises(ConfigError, match="time_limit must be one of \\['package', 'own'\\]"):
        import dataclasses

        dataclasses.replace(get_family("budget_envs:NEVER_ENDS"), time_limit="mine")


def test_a_run_of_an_env_that_never_ends_trains_its_nominal_episodes(tmp_path):
    cfg = _cfg("budget_envs:NEVER_ENDS")
    cur, lr = scheme_curriculum(cfg, "manual")
    res = train(cfg, cur, tmp_path / "runs" / "manual" / "seed_03", learning_rate=lr,
                scheme="manual", seed=3, progress=False)
    assert res.episodes >= cfg.train.episodes
    assert [s["episode"] for s in res.switches][1:] == cur.changepoints  # every stage reached


def test_a_curriculum_counted_in_timesteps_switches_at_its_share_of_the_timesteps(tmp_path):
    cfg = _cfg("budget_envs:TEN_TIMES_LONGER", unit="timesteps", episodes=40)
    cur, lr = scheme_curriculum(cfg, "manual")  # changepoints in nominal episodes
    res = train(cfg, cur, tmp_path / "run", learning_rate=lr, scheme="manual", seed=0,
                progress=False)
    stored = json.loads((tmp_path / "run" / "config.json").read_text())["curriculum"]
    total = cfg.total_timesteps  # 40 x 50
    assert stored["unit"] == "timesteps" and stored["budget"] == total
    starts = [round(c * total / cfg.train.episodes) for c in cur.changepoints]
    assert [s["start"] for s in stored["stages"]][1:] == starts
    # Every stage began at the first episode boundary at or after its timestep (500-step
    # episodes, two envs): the episode count alone would not have left the first stage.
    switched = [s["timestep"] for s in res.switches][1:]
    assert len(switched) == len(starts) and all(
        t >= start for t, start in zip(switched, starts, strict=True))
    assert res.episodes < cur.changepoints[0]


def _two_schemes(cfg, root, seed=3):
    for scheme in ("default", "manual"):
        cur, lr = scheme_curriculum(cfg, scheme)
        train(cfg, cur, root / "runs" / scheme / f"seed_{seed:02d}", learning_rate=lr,
              scheme=scheme, seed=seed, progress=False)


def test_runs_that_trained_a_fraction_of_their_episodes_stop_the_study(tmp_path):
    cfg = _cfg("budget_envs:TEN_TIMES_LONGER")
    _two_schemes(cfg, tmp_path)
    with pytest.raises(ConfigError) as err:
        check_runs(cfg, tmp_path)
    line = str(err.value)
    assert "default/seed_03 trained 0 of its 12 nominal episodes (fewer than half; 2 run(s)" \
        in line and "longer than the 50 agent steps" in line
    assert "time_limit = 'own'" in line and "train.unit = 'timesteps'" in line


def test_schemes_that_trained_identical_episodes_stop_the_study(tmp_path):
    cfg = _cfg("budget_envs:IGNORES_LEVEL")
    _two_schemes(cfg, tmp_path)
    with pytest.raises(ConfigError, match=r"schemes \['default', 'manual'\] trained identical "
                                          r"episodes with seed 3 .* reset\(options=...\)"):
        check_runs(cfg, tmp_path)
    ok = _cfg("budget_envs:NEVER_ENDS")  # the same, with an env that reads its parameter
    _two_schemes(ok, tmp_path / "reads")
    check_runs(ok, tmp_path / "reads")
