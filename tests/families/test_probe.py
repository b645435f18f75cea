"""``EnvFamily.probe`` beyond building and resetting: a declared parameter the env never
reads is warned about in one line, and a metric the env's info does not give is refused in
one line before any training. The shipped families pass both checks silently."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from bocurriculum.config import load_config
from bocurriculum.curriculum import Setting
from bocurriculum.errors import ConfigError
from bocurriculum.evaluation import EvalSet, SettingSets
from bocurriculum.families import EnvFamily, Metric, Param, base, get_family

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "cartpole_family.py"


class FallEnv(gym.Env):
    """A ball falling under ``gravity`` and pushed sideways by ``wind``, from reset options
    (or constructor arguments). Which of them it reads is a class attribute, so that one
    test can make an env that ignores one; ``obstacle_prob`` reaches only the info (the
    count of ``obstacles``).
    An episode lasts ``length`` steps; ``score`` is in the info of its last step only."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float64)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    reads = ("gravity", "wind")
    length = 30
    echo = False  # the info repeats the parameters' values

    def __init__(self, gravity: float = 10.0, wind: float = 0.0, obstacle_prob: float = 0.0):
        self.params = {"gravity": gravity, "wind": wind, "obstacle_prob": obstacle_prob}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.params.update(options or {})
        self.pos = self.np_random.normal(size=2)
        self.t = 0
        return self.pos.copy(), {}

    def step(self, action):
        g = self.params["gravity"] if "gravity" in self.reads else 10.0
        w = self.params["wind"] if "wind" in self.reads else 0.0
        self.pos = self.pos + 0.01 * np.array([w + float(action[0]), -g])
        self.t += 1
        done = self.t >= self.length
        info = {"height": float(self.pos[1]), "hits": 0,
                "obstacles": int(self.params["obstacle_prob"] * 10)
                if "obstacle_prob" in self.reads else 0}
        if self.echo:
            info.update(self.params)
        if done:
            info["score"] = float(-abs(self.pos[0]))
        return self.pos.copy(), float(-abs(self.pos[0])), done, False, info


def fall_family(factory=FallEnv, **changes) -> EnvFamily:
    params = changes.pop("params", (Param("gravity", 5.0, 15.0, 10.0),
                                    Param("wind", 0.0, 4.0, 0.0)))
    names = tuple(p.name for p in params)
    point = tuple(p.default for p in params)
    stages = changes.pop("stages", (dict(zip(names, point)),) * 2)  # the defaults, twice
    kwargs = {
        "name": "mine", "factory": factory, "params": params,
        "settings": {"s": Setting("s", tuple(stages), (500,), None, ((400, 600),), (50.0,),
                                  2.0, 3e-4)},
        "eval_sets": {"easy": EvalSet("easy", names, (point,)),
                      "hard": EvalSet("hard", names, (point,))},
        "setting_sets": {"s": SettingSets("easy", "hard", ("easy", "hard"))},
    }
    kwargs.update(changes)
    return EnvFamily(**kwargs)


def env_class(**attrs):
    return type("Env", (FallEnv,), attrs)


def _probe(family, **kwargs) -> list[str]:
    said: list[str] = []
    returned = family.probe(family.settings["s"].stages, warn=said.append, **kwargs)
    assert returned == said
    assert all("\n" not in line for line in said), said
    return said


# ----------------------------------------------------------------- parameters the env ignores
def test_a_parameter_the_env_ignores_is_warned_about_in_one_line_on_stderr(capsys):
    family = fall_family(env_class(reads=("gravity",)))
    family.probe(family.settings["s"].stages)  # the default channel: stderr
    err = capsys.readouterr().err.splitlines()
    assert err == [(
        "warning: family 'mine': parameter 'wind' changed neither observations, rewards nor "
        f"info over {base.PROBE_STEPS} seeded steps at 0.0 and 4.0: does the env read it "
        "(apply = 'reset' passes it as reset(options=...))?")]


def test_parameters_the_env_reads_are_not_warned_about():
    assert _probe(fall_family()) == []
    # one that reaches only the info (an obstacle count) counts as read
    family = fall_family(env_class(reads=("gravity", "wind", "obstacle_prob")),
                         params=(Param("gravity", 5.0, 15.0, 10.0),
                                 Param("obstacle_prob", 0.0, 1.0, 0.0)))
    assert _probe(family) == []
    # or only a text of the info
    family = fall_family(_SurfaceEnv, params=(Param("gravity", 5.0, 15.0, 10.0),
                                              Param("obstacle_prob", 0.0, 1.0, 0.0)))
    assert _probe(family) == []
    assert len(_probe(fall_family(type("Env", (_SurfaceEnv,), {"text": False}),
                                  params=family.params))) == 1


class _SurfaceEnv(FallEnv):
    """FallEnv whose ``obstacle_prob`` only changes a text of its info (where ``text``)."""

    text = True

    def step(self, action):
        *out, info = super().step(action)
        icy = self.text and self.params["obstacle_prob"] > 0.5
        return *out, {**info, "surface": "ice" if icy else "rock"}


def test_a_rebuild_family_is_probed_through_its_constructor():
    family = fall_family(env_class(reads=("wind",)), apply="rebuild")
    (line,) = _probe(family)
    assert "parameter 'gravity' changed neither" in line and "at 5.0 and 15.0" in line
    assert "apply = 'rebuild' passes it as a constructor argument" in line
    assert _probe(fall_family(apply="rebuild")) == []


def test_an_info_that_only_echoes_the_parameters_does_not_count_as_reading_them():
    family = fall_family(env_class(reads=("gravity",), echo=True))
    (line,) = _probe(family)
    assert "parameter 'wind' changed neither" in line


class _SteepEnv(FallEnv):
    """Fails to reset with ``gravity`` above 12 (its declared range goes to 15)."""

    def reset(self, *, seed=None, options=None):
        if (options or {}).get("gravity", 0.0) > 12:
            raise RuntimeError("too steep")
        return super().reset(seed=seed, options=options)


def test_an_env_failing_at_a_declared_end_is_checked_at_the_stages_instead():
    stages = ({"gravity": 8.0, "wind": 0.0}, {"gravity": 11.0, "wind": 0.0})
    assert _probe(fall_family(_SteepEnv, stages=stages)) == []
    (line,) = _probe(fall_family(type("Env", (_SteepEnv,), {"reads": ("wind",)}),
                                 stages=stages))
    assert "parameter 'gravity' changed neither" in line and "at 8.0 and 11.0" in line
    (line,) = _probe(fall_family(_SteepEnv))  # the stages keep it fixed: nothing to fall to
    assert line == ("family 'mine': could not check that parameter 'gravity' reaches the "
                    "env: at gravity = 15.0: RuntimeError: too steep (the others at their "
                    "defaults)")


# ----------------------------------------------------------------- metrics and the env's info
def test_a_misspelt_metric_fails_in_one_line_naming_it_and_the_info_keys():
    family = fall_family(metrics=(Metric("height"), Metric("hit", "int")))
    with pytest.raises(ConfigError) as err:
        _probe(family)
    text = str(err.value)
    assert "\n" not in text
    assert text.startswith("family 'mine', stage 0 ")
    assert (f"metric 'hit' is in no info the env gave over its {FallEnv.length}-step "
            "episode (its info keys: ['height', 'hits', 'obstacles', 'score'])") in text


def test_metrics_the_env_gives_pass_even_at_the_episodes_end_only_and_derived_ones_too():
    family = fall_family(metrics=(
        Metric("height"), Metric("hits", "int"), Metric("score"),  # score: last step only
        Metric("ratio", derive=lambda m: m["hits"] / 2)))  # derived: not in the info
    assert _probe(family) == []


def test_a_metric_missing_from_an_episode_that_does_not_end_is_warned_about(monkeypatch):
    monkeypatch.setattr(base, "PROBE_MAX_STEPS", 10)  # before its episode's 30 steps end
    (line,) = _probe(fall_family(metrics=(Metric("score"),)))
    assert ("metric 'score' is in no info the env gave over the first 10 steps of an episode "
            "that had not ended (its info keys: ['height', 'hits', 'obstacles'])") in line


def test_an_env_that_fails_to_step_is_refused_in_one_line():
    def step(self, action):
        raise ValueError("bad action")

    family = fall_family(env_class(step=step))  # with no metric to look for too
    with pytest.raises(ConfigError, match="stage 0 .*: the env failed to step: ValueError: "
                                          "bad action") as err:
        _probe(family)
    assert "\n" not in str(err.value)


# ----------------------------------------------------------------- the shipped families
@pytest.mark.parametrize("spec", ["carracing", "lunar-lander", f"{EXAMPLE}:FAMILY"])
def test_the_shipped_families_probe_without_a_warning(spec):
    family = get_family(spec)
    cfg = load_config("smoke", overrides={"env": {"family": spec}})
    for setting in family.settings.values():
        said: list[str] = []
        assert family.probe(setting.stages, cfg.env.kwargs(), warn=said.append) == []
        assert said == []
    if family.metrics:  # CarRacing's are in the info of every step
        env, _ = family.open(family.defaults, cfg.env.kwargs(), seed=0)
        *_, info = env.step(env.action_space.sample())
        assert {m.name for m in family.metrics if m.derive is None} <= set(info)
        env.close()
