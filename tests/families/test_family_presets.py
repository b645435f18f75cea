"""Presets for any family: quick, benchmark and gate take the study design of the shipped
presets with a family's own declared PPO settings and budget (or are refused in one line
saying what to declare), and the power line says where its sd comes from: measured in the
output directory, the family's declared ``detect_sd``, else CarRacing's default."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from bocurriculum.config import (
    FAMILY_PRESETS,
    PPOConfig,
    _merge,
    from_dict,
    load_config,
    preset_data,
)
from bocurriculum.errors import ConfigError
from bocurriculum.families import get_family
from bocurriculum.stats import seeds_to_detect
from bocurriculum.study.estimate import power_line

ROOT = Path(__file__).resolve().parents[2]
CARTPOLE = f"{ROOT / 'examples' / 'cartpole_family.py'}:FAMILY"  # declares no ppo, budget, sd

PPO = {"n_steps": 128, "batch_size": 32, "n_epochs": 3, "learning_rate": 1e-3, "gamma": 0.98}
BUDGET = {"env": {"max_steps": 100, "frame_skip": 1},
          "train": {"episodes": 300, "eval_every": 30}}
#: The cartpole example with its own PPO settings, budget and measured sd declared, and one
#: change of its own to the gate preset.
DECLARED = dataclasses.replace(get_family(CARTPOLE), name="cartpole-declared", ppo=PPO,
                               budget=BUDGET, detect_sd=7.5,
                               presets={"gate": {"eval": {"seeds": 6}}})
SPEC = f"{__name__}:DECLARED"


def _load(preset, family, **overrides):
    env = {"family": family, **overrides.pop("env", {})}
    return load_config(preset, overrides={"env": env, **overrides})


def _one_line(err):
    assert "\n" not in str(err.value), str(err.value)


@pytest.mark.parametrize("preset", FAMILY_PRESETS)
def test_a_family_with_its_ppo_and_budget_gets_the_presets_study_design(preset):
    cfg = _load(preset, SPEC)
    ours = load_config(preset)  # CarRacing's: the same study design
    assert cfg.family.name == "cartpole-declared" and cfg.setting == "pole"
    # its PPO settings, the rest at PPOConfig's defaults (none of the preset's CarRacing ones)
    assert cfg.ppo == PPOConfig(**PPO)
    assert ours.ppo.log_std_init == -0.5 and cfg.ppo.log_std_init == 0.0
    # its budget, at every one of the three presets (gate's 1000 episodes are CarRacing's)
    assert (cfg.train.episodes, cfg.env.max_steps, cfg.env.frame_skip,
            cfg.train.eval_every) == (300, 100, 1, 30)
    assert cfg.total_timesteps == 300 * 100
    # the preset's study design: seeds, trials, warm-up, confirmation, tests
    assert cfg.search == ours.search
    assert cfg.train.n_envs == ours.train.n_envs == 4
    assert cfg.train.checkpoint_every == ours.train.checkpoint_every
    assert cfg.eval.test_episodes == ours.eval.test_episodes
    assert cfg.eval.seeds == (6 if preset == "gate" else ours.eval.seeds)  # its own change
    # the published BO curriculum is CarRacing's: left out where the setting has none
    assert cfg.study.schemes == tuple(s for s in ours.study.schemes if s != "paper-bo")
    assert cfg.study.reference == ours.study.reference
    assert cfg.study.detect_sd == 7.5


@pytest.mark.parametrize("preset", FAMILY_PRESETS)
def test_a_family_without_them_is_refused_in_one_line_naming_what_to_declare(preset):
    with pytest.raises(ConfigError, match=r"family 'cartpole-length' does not adapt it; its "
                       r"presets: \['smoke'\]: declare its EnvFamily's ppo \(its \[ppo\] "
                       r"settings\) and budget \(env.max_steps, env.frame_skip, "
                       r"train.episodes\)") as err:
        _load(preset, CARTPOLE)
    _one_line(err)
    # the other presets are still the family's to name, declared or not
    with pytest.raises(ConfigError, match=r"its presets: \['benchmark', 'gate', 'quick'\]: "
                       "name the preset in its presets") as err:
        _load("paper", SPEC)
    _one_line(err)


def test_ppo_and_budget_are_checked_when_the_family_is_declared():
    base = get_family(CARTPOLE)
    for changes, message in [
            ({"ppo": PPO}, "declare ppo and budget together .* got only ppo"),
            ({"budget": BUDGET}, "got only budget"),
            ({"ppo": PPO, "budget": {"env": {"max_steps": 100}, "train": {"episodes": 3}}},
             r"budget must give env.frame_skip \(a run is"),
            ({"ppo": PPO, "budget": {"eval": {"seeds": 3}}}, "budget must map 'env' and"),
            ({"ppo": [1], "budget": BUDGET}, "ppo must be a mapping of"),
            ({"detect_sd": 0.0}, "detect_sd must be a finite number > 0")]:
        with pytest.raises(ConfigError, match=message) as err:
            dataclasses.replace(base, **changes)
        _one_line(err)


def test_carracing_and_the_lunar_landers_presets_keep_their_values():
    quick, gate = load_config("quick"), load_config("gate")
    assert (quick.setting, quick.env.frame_skip, quick.train.episodes, quick.ppo.n_steps,
            quick.ppo.log_std_init, quick.study.detect_sd) == ("both", 4, 400, 256, -0.5, 100.0)
    assert gate.train.episodes == 1000 and "paper-bo" in gate.study.schemes
    assert load_config("harder-search").study.detect_sd == 57.5
    # the lander's quick, as its measured study ran it (its old changes to quick)
    old = {"setting": "wind", "env": {"family": "lunar-lander", "frame_skip": 1,
                                      "max_steps": 250},
           "train": {"episodes": 800, "eval_every": 100, "checkpoint_every": 100,
                     "unit": "timesteps"},
           "ppo": {"n_steps": 1024, "batch_size": 64, "n_epochs": 4, "learning_rate": 3e-4,
                   "curriculum_learning_rate": 3e-4, "ent_coef": 0.01, "gamma": 0.999}}
    lander = _load("quick", "lunar-lander")
    assert lander.identity() == from_dict(
        _merge({**preset_data("quick"), "preset": "quick"}, old)).identity()
    assert lander.ppo.log_std_init == -0.5 and lander.total_timesteps == 200_000
    smoke = _load("smoke", "lunar-lander")
    assert (smoke.env.max_steps, smoke.ppo.n_steps, smoke.train.episodes) == (100, 64, 12)
    lander_gate = _load("gate", "lunar-lander")
    assert (lander_gate.train.episodes, lander_gate.eval.seeds, lander_gate.study.schemes) == (
        800, 10, ("default", "manual", "uniform", "hard", "reverse"))
    assert {_load(p, "lunar-lander").study.detect_sd for p in ("smoke", *FAMILY_PRESETS)} == {
        87.1}


def test_the_power_line_says_where_its_sd_comes_from(tmp_path):
    seeds = {"eval": {"seeds": 6}}
    # the family's declared sd, measured in its studies; study.detect plans with it
    line = power_line(_load("quick", SPEC, **seeds), tmp_path)
    assert "sd of a seed's difference 7.5, the detect_sd of family 'cartpole-declared', " \
           "measured in its studies" in line
    lander = _load("quick", "lunar-lander", study={"detect": 100.0})
    assert lander.eval.seeds == seeds_to_detect(100.0, 87.1) != seeds_to_detect(100.0, 100.0)
    assert "sd of a seed's difference 87.1, the detect_sd of family 'lunar-lander'" in \
        power_line(lander, tmp_path)
    # a family that declares none: CarRacing's default, said as such
    line = power_line(_load("smoke", CARTPOLE, **seeds), tmp_path)
    assert "sd of a seed's difference 100, CarRacing's default (100), not measured for this " \
           "family: set study.detect_sd" in line
    # a stated study.detect_sd, and CarRacing's own, are study.detect_sd
    for cfg in (_load("smoke", CARTPOLE, study={"detect_sd": 5.0}, **seeds),
                load_config("smoke", overrides=seeds)):
        line = power_line(cfg, tmp_path)
        assert "study.detect_sd, no tested runs" in line and "CarRacing's default" not in line
    # tested runs in the directory: measured there, whatever the family declares
    cfg = _load("quick", SPEC, **seeds)
    ref = cfg.study.compared_with
    other = next(s for s in cfg.study.schemes if s != ref)
    summary = {ref: {str(s): {"hard": {"return_mean": 5.0}} for s in (1, 2, 3)},
               other: {str(s): {"hard": {"return_mean": 5.0 + s}} for s in (1, 2, 3)}}
    (tmp_path / "eval").mkdir()
    (tmp_path / "eval" / "summary.json").write_text(json.dumps(summary))
    line = power_line(cfg, tmp_path)
    assert f"sd of a seed's difference 1, measured in {tmp_path}" in line
    assert "detect_sd of family" not in line
