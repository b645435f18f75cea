"""Env families: the declaration's checks, loading a user's family, the rebuild path and
discrete actions. The smoke studies of the built-in lunar-lander family and of the example
family run through the command line, as a user runs them."""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from bocurriculum.config import load_config
from bocurriculum.curriculum import Curriculum, CurriculumSchedule, CurriculumWrapper, Setting
from bocurriculum.errors import ConfigError
from bocurriculum.evaluation import EvalSet, SettingSets, episode_specs, evaluate
from bocurriculum.families import EnvFamily, Param, get_family

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "cartpole_family.py"


# ----------------------------------------------------------------- a small family
class ToyEnv(gym.Env):
    """A one-step env whose observation is its parameter ``level`` (reset options)."""

    observation_space = gym.spaces.Box(-10, 10, (1,), np.float32)
    action_space = gym.spaces.Box(-1, 1, (1,), np.float32)

    def __init__(self, size: int = 1, level: float = 0.0):
        self.level = level
        self.observation_space = gym.spaces.Box(-10, 10, (size,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.level = float((options or {}).get("level", self.level))
        if self.level > 8:
            raise RuntimeError("too steep")
        value = np.nan if self.level < -8 else self.level
        return np.full(self.observation_space.shape, value, np.float32), {}

    def step(self, action):
        return np.full(self.observation_space.shape, self.level, np.float32), 1.0, True, False, {}


def toy_family(**changes) -> EnvFamily:
    stages = changes.pop("stages", ({"level": 0.0}, {"level": 1.0}))
    kwargs = {
        "name": "toy", "factory": ToyEnv,
        "params": (Param("level", -10.0, 10.0, 0.0),),
        "settings": {"s": Setting("s", tuple(stages), (500,), None, ((400, 600),), (50.0,), 2.0,
                               3e-4)},
        "eval_sets": {"easy": EvalSet("easy", ("level",), ((0.0,),)),
                   "hard": EvalSet("hard", ("level",), ((1.0,), (2.0,)))},
        "setting_sets": {"s": SettingSets("easy", "hard", ("easy", "hard"))},
    }
    kwargs.update(changes)
    return EnvFamily(**kwargs)


def _one_line(err: pytest.ExceptionInfo) -> str:
    text = str(err.value)
    assert "\n" not in text, text
    return text


@pytest.mark.parametrize("change, message", [
    ({"params": (Param("level", -10.0, 10.0, 11.0),)}, "default 11.0 outside its range"),
    ({"params": (Param("level", 5.0, -5.0, 0.0),)}, "empty range"),
    ({"params": (Param("level", None, 10.0, 0.0),)}, "needs a finite range"),
    ({"stages": ({"level": 0.0}, {"speed": 1.0})}, "unknown env parameter 'speed'"),
    ({"stages": ({"level": 0.0}, {"level": 12.0})}, r"level must be in \[-10.0, 10.0\]"),
    ({"params": (Param("length", 0.0, 1.0, 0.5),)}, "taken by the logs' own columns"),
    ({"env_id": "CartPole-v1"}, "exactly one of env_id and factory"),
    ({"apply": "sometimes"}, "apply must be one of"),
    ({"setting_sets": {"s": SettingSets("easy", "nope", ())}}, "names hard set 'nope'"),
])
def test_a_malformed_family_fails_in_one_line_naming_what_is_wrong(change, message):
    with pytest.raises(ConfigError, match=message) as err:
        toy_family(**change)
    _one_line(err)


@pytest.mark.parametrize("stages, message", [
    (({"level": 0.0}, {"level": 9.0}), "failed to build or reset: RuntimeError: too steep"),
    (({"level": 0.0}, {"level": -9.0}), "reset returned a non-finite observation"),
])
def test_an_env_that_fails_its_probe_is_refused_before_training(stages, message):
    family = toy_family(stages=stages)
    with pytest.raises(ConfigError, match=message) as err:
        family.probe(family.settings["s"].stages)
    assert "stage 1" in _one_line(err)


def test_an_observation_space_that_changes_between_stages_is_refused():
    family = toy_family(params=(Param("size", 1, 3, 1),), apply="rebuild",
                        stages=({"size": 1}, {"size": 2}),
                        eval_sets={"easy": EvalSet("easy", ("size",), ((1.0,),)),
                                   "hard": EvalSet("hard", ("size",), ((2.0,),))},
                        factory=lambda size: ToyEnv(size=int(size)))
    with pytest.raises(ConfigError, match="differs from stage 0's") as err:
        family.probe(family.settings["s"].stages)
    _one_line(err)


# ----------------------------------------------------------------- loading a family
USER_MODULE = """
from bocurriculum.curriculum import Setting
from bocurriculum.evaluation import EvalSet, SettingSets
from bocurriculum.families import EnvFamily, Param

FAMILY = EnvFamily(
    name="user-pendulum", env_id="Pendulum-v1", apply="rebuild",
    params=(Param("g", 1.0, 20.0, 10.0),),
    settings={"g": Setting("g", ({"g": 5.0}, {"g": 10.0}), (500,), None, ((400, 600),),
                           (50.0,), 2.0, 3e-4)},
    eval_sets={"easy": EvalSet("easy", ("g",), ((5.0,),)),
               "hard": EvalSet("hard", ("g",), ((10.0,), (15.0,)))},
    setting_sets={"g": SettingSets("easy", "hard", ("easy", "hard"))},
)
NOT = 3
"""


def test_a_family_loads_from_a_module_or_a_file_and_bad_specs_say_why(tmp_path, monkeypatch):
    (tmp_path / "mypkg_envs_test.py").write_text(USER_MODULE)
    monkeypatch.syspath_prepend(str(tmp_path))
    family = get_family("mypkg_envs_test:FAMILY")
    assert family.name == "user-pendulum"
    assert get_family(f"{tmp_path / 'mypkg_envs_test.py'}:FAMILY").name == "user-pendulum"
    env = family.make({"g": 15.0})  # a Gymnasium id, rebuilt with its constructor argument
    assert env.unwrapped.g == 15.0
    for spec, message in [("no_such_module_x:FAMILY", "cannot import module"),
                          ("mypkg_envs_test:MISSING", "has no attribute 'MISSING'"),
                          ("mypkg_envs_test:NOT", "is 'int', not an EnvFamily"),
                          ("weather", "must be one of"),
                          (f"{tmp_path}/absent.py:FAMILY", "no file")]:
        with pytest.raises(ConfigError, match=message) as err:
            get_family(spec)
        _one_line(err)


def test_a_config_file_names_the_family_and_carracing_keeps_its_identity(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'[env]\nfamily = "{EXAMPLE}:FAMILY"\n')
    loaded = load_config("smoke", cfg)
    assert loaded.family.name == "cartpole-length" and loaded.setting == "pole"
    # the default family is left out of a run's identity, as configs written before families
    default = load_config("smoke")
    assert "family" not in default.identity()["env"]
    assert loaded.identity()["env"]["family"] == f"{EXAMPLE}:FAMILY"


def test_a_preset_the_family_does_not_adapt_is_refused():
    with pytest.raises(ConfigError, match="family 'lunar-lander' does not adapt it"):
        load_config("paper", overrides={"env": {"family": "lunar-lander"}})
    with pytest.raises(ConfigError, match="env.obs_type must be one of"):
        load_config("smoke", overrides={"env": {"family": "lunar-lander", "obs_type": "pixels"}})


# ----------------------------------------------------------------- the rebuild path
def test_a_rebuild_family_makes_a_new_env_per_stage_and_keeps_its_generator():
    family = get_family("lunar-lander")
    stages = [dict(s) for s in family.settings["wind"].stages]
    cur = Curriculum.from_changepoints([1, 2, 3], stages, 4)
    schedule = CurriculumSchedule(cur)
    env = CurriculumWrapper(family.make(stages[0]), schedule,
                            rebuild=lambda p: family.make(p), params=stages[0])
    env.reset(seed=5)
    seen = []
    for _ in range(4):
        generator = env.env.unwrapped.np_random
        seen.append((env.env.unwrapped.wind_power, env.env.unwrapped.turbulence_power))
        done = False
        while not done:
            _, _, term, trunc, info = env.step(np.zeros(2, np.float32))
            done = term or trunc
        assert info["psi"] == stages[len(seen) - 1]
        env.reset()
        if len(seen) < 4:  # a new env for the next stage, the same generator carried over
            assert env.env.unwrapped.np_random is generator
    assert seen == [(s["wind_power"], s["turbulence_power"]) for s in stages]


# ----------------------------------------------------------------- discrete actions
def test_a_discrete_policy_acts_greedily_and_its_stochastic_mode_is_seeded(tmp_path):
    from stable_baselines3 import PPO

    from bocurriculum.training import ModelPolicy

    family = get_family(f"{EXAMPLE}:FAMILY")
    env = family.make()
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.save(tmp_path / "m.zip")
    specs = episode_specs(family.eval_set("hard"), 4, "test")
    runs = {mode: [evaluate(specs, ModelPolicy(path=tmp_path / "m.zip", mode=mode), {},
                            family) for _ in range(2)] for mode in ("mean", "stochastic")}
    for mode, (a, b) in runs.items():
        assert [r.episode_return for r in a] == [r.episode_return for r in b], mode
    assert ([r.episode_return for r in runs["mean"][0]]
            != [r.episode_return for r in runs["stochastic"][0]])
    assert [r.pole_length for r in runs["mean"][0]] == [s.pole_length for s in specs]


# ----------------------------------------------------------------- smoke studies
def _run(args, cwd, env=None):
    return subprocess.run([sys.executable, "-m", "bocurriculum", *args], cwd=cwd,
                          capture_output=True, text=True, check=False, env=env)


def _episodes(path: Path) -> list[dict]:
    with path.open() as f:
        return list(csv.DictReader(f))


@pytest.mark.slow
@pytest.mark.parametrize("family, params", [
    ("lunar-lander", ["gravity", "wind_power", "turbulence_power"]),
    ("examples/cartpole_family.py:FAMILY", ["pole_length", "force"]),
])
def test_a_smoke_study_of_a_family_writes_a_report_naming_its_parameters(tmp_path, family,
                                                                          params):
    out = tmp_path / "study"
    # the example family records the study's video (its env renders: probed before work)
    video = [] if family.startswith("examples/") else ["--set", "eval.video=false"]
    # no XDG_RUNTIME_DIR, as on a headless machine: SDL's complaint must not reach the output
    env = {k: v for k, v in os.environ.items() if k != "XDG_RUNTIME_DIR"}
    proc = _run(["run", "--family", family, "--preset", "smoke", "--out", str(out), "--quiet",
                 *video], ROOT, env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "XDG_RUNTIME_DIR" not in proc.stderr + proc.stdout
    assert (out / "eval" / "bo_hard.gif").exists() == bool(not video)
    report = (out / "report.md").read_text()
    assert f"parameters ψ = [{', '.join(params)}]" in report
    assert "## Test results" in report and "## Table I:" not in report
    # the paper, its tables' columns, its ordering and a racing domain's words are
    # CarRacing's (its report hook), not this family's
    for absent in ("Banerjee", "Table II", "(paper)", "paper's ordering", "track", "kappa", "κ",
                   "ψ = [κ"):
        assert absent not in report, absent
    assert "## Curricula" in report
    rows = _episodes(out / "runs" / "manual" / "seed_03" / "episodes.csv")
    assert list(rows[0])[3:3 + len(params)] == params
    stages = {r["stage"] for r in rows}
    assert len(stages) >= 2, stages  # the curriculum switched stages
    summary = json.loads((out / "eval" / "summary.json").read_text())
    assert set(summary) == {"default", "manual", "bo"}
    # rerunning the command resumes: nothing is trained again
    again = _run(["run", "--family", family, "--preset", "smoke", "--out", str(out), "--quiet",
                  *video], ROOT)
    assert again.returncode == 0, again.stderr[-2000:]
    assert json.loads((out / "eval" / "summary.json").read_text()) == summary


def test_a_rebuild_family_run_is_the_same_twice(tmp_path):
    from bocurriculum.training import train

    cfg = load_config("smoke", overrides={"env": {"family": "lunar-lander"}})
    cur = cfg.setting_obj.manual_curriculum(cfg.train.episodes)
    a = train(cfg, cur, tmp_path / "a", progress=False)
    b = train(cfg, cur, tmp_path / "b", progress=False)
    assert (Path(a.run_dir) / "episodes.csv").read_bytes() == \
        (Path(b.run_dir) / "episodes.csv").read_bytes()


def test_an_unknown_family_on_the_command_line_fails_before_any_work(tmp_path):
    proc = _run(["run", "--family", "nosuchmod:FAMILY", "--preset", "smoke", "--out",
                 str(tmp_path / "s")], ROOT)
    assert proc.returncode == 2
    assert "cannot import module 'nosuchmod'" in proc.stderr
    assert not (tmp_path / "s").exists()


def test_the_family_is_a_frozen_declaration():
    family = toy_family()
    with pytest.raises(dataclasses.FrozenInstanceError):
        family.name = "other"


# ----------------------------------------------------------------- the video
class _RenderingToy(ToyEnv):
    """ToyEnv that takes a render mode and renders ``frame`` (a shape, or None)."""

    frame: tuple | None = (6, 8, 3)

    def __init__(self, render_mode=None, **kwargs):
        super().__init__(**kwargs)
        self.render_mode = render_mode

    def render(self):
        return None if self.frame is None else np.zeros(self.frame, np.uint8)


class _GreyToy(_RenderingToy):
    frame = (6, 8)


class _BlankToy(_RenderingToy):
    frame = None


def test_the_render_probe_says_why_an_env_cannot_give_the_video():
    level = {"level": 0.0}
    assert toy_family(factory=_RenderingToy).probe_render(level) is None
    why = toy_family().probe_render(level)  # ToyEnv takes no render_mode
    assert why.startswith("family 'toy''s env does not build with render_mode='rgb_array' "
                          "(TypeError:"), why
    assert "rendered (6, 8) with render_mode='rgb_array', not an RGB frame" in \
        toy_family(factory=_GreyToy).probe_render(level)
    assert "rendered nothing" in toy_family(factory=_BlankToy).probe_render(level)
    with pytest.raises(ConfigError, match="renders must be true, false or unset"):
        toy_family(renders="yes")


PYGAME_RENDER = """
from bocurriculum.families import get_family
family = get_family({example!r} + ":FAMILY")
assert family.probe_render(family.defaults) is None
print("rendered")
"""


def test_a_pygame_render_prints_no_sdl_complaint_about_xdg_runtime_dir():
    """SDL prints "error: XDG_RUNTIME_DIR is invalid or not set" when it is unset (a headless
    machine): a line that looks like the package's own error. The render probe and the video
    give SDL a private one instead; a usable one is left as it is."""
    env = {k: v for k, v in os.environ.items() if k != "XDG_RUNTIME_DIR"}
    proc = subprocess.run([sys.executable, "-c", PYGAME_RENDER.format(example=str(EXAMPLE))],
                          capture_output=True, text=True, check=False, env=env, cwd=ROOT)
    assert proc.returncode == 0 and "rendered" in proc.stdout, proc.stderr[-2000:]
    assert "XDG_RUNTIME_DIR" not in proc.stderr + proc.stdout


def test_a_usable_xdg_runtime_dir_is_kept(tmp_path, monkeypatch):
    from bocurriculum.evaluation.video import quiet_sdl

    mine = tmp_path / "xdg"
    mine.mkdir(mode=0o700)
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(mine))
    quiet_sdl()
    assert os.environ["XDG_RUNTIME_DIR"] == str(mine)
    mine.chmod(0o755)  # open to others: not usable, replaced by a private one
    quiet_sdl()
    private = Path(os.environ["XDG_RUNTIME_DIR"])
    assert private != mine and private.is_dir() and private.stat().st_mode & 0o077 == 0


def test_a_study_whose_env_cannot_render_skips_its_video_before_any_work(tmp_path, capsys):
    from bocurriculum.study.pipeline import Study

    cfg = load_config("smoke", overrides={"env": {"family": "lunar-lander"}})
    study = Study(cfg, tmp_path / "s")
    assert study.video_skipped is None  # the lander renders: probed, and fine
    for renders, why in ((False, "declares renders = False"), (None, "does not build")):
        study = Study(cfg, tmp_path / "s")
        # None: probed, and the env's factory refuses render_mode
        study.family = dataclasses.replace(cfg.family, renders=renders, **(
            {} if renders is False else {"factory": ToyEnv, "env_id": None}))
        assert why in study.video_skipped
        assert study.video() is None  # and nothing is recorded at the end
    study = Study(load_config("smoke", overrides={"eval": {"video": False}}), tmp_path / "t")
    assert study.video_skipped is None and not study.wants_video()
    assert Study(load_config("smoke"), tmp_path / "u").video_skipped is None  # CarRacing: declared
