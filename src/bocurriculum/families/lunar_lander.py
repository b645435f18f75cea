"""The lunar-lander family: Gymnasium's LunarLander (continuous actions), from calm to windy.

Its parameters are constructor arguments of the env, so a stage change rebuilds the env
(``apply = "rebuild"``; the new env takes over the old one's random generator):

- ``gravity``: the moon's gravity (m/s², negative; Gymnasium allows (-12, 0));
- ``wind_power``: the strength of the side wind (Gymnasium's default 15; it warns above 20);
- ``turbulence_power``: the strength of the rotational turbulence (default 1.5; warns above 2).

Wind is always enabled; ``wind_power = turbulence_power = 0`` is the calm lander. The
``wind`` setting rises from calm to Gymnasium's default wind in four stages; its hard set
is the 5 x 5 grid of wind and turbulence up to (20, 2), its levels the grid's diagonal. No
extra install: Gymnasium's Box2D extra is already a dependency.
"""

from __future__ import annotations

from bocurriculum.curriculum.settings import Setting
from bocurriculum.evaluation.sets import EvalSet, SettingSets, grid
from bocurriculum.families.base import EnvFamily, Param

ENV_ID = "LunarLander-v3"
NAMES = ("gravity", "wind_power", "turbulence_power")
WIND = (0.0, 5.0, 10.0, 15.0, 20.0)
TURBULENCE = (0.0, 0.5, 1.0, 1.5, 2.0)


def make_lander(**kwargs):
    """LunarLander with continuous actions and wind enabled (Gymnasium's time limit of 1000
    steps kept)."""
    import gymnasium as gym

    return gym.make(ENV_ID, continuous=True, enable_wind=True, disable_env_checker=True,
                    **kwargs)


def _stage(wind: float, turbulence: float, gravity: float = -10.0) -> dict[str, float]:
    return {"gravity": gravity, "wind_power": wind, "turbulence_power": turbulence}


def _set(name, points, description=""):
    return EvalSet(name, NAMES, points, description)


SETTINGS = {
    "wind": Setting(
        name="wind",
        stages=(_stage(0.0, 0.0), _stage(5.0, 0.5), _stage(10.0, 1.0), _stage(15.0, 1.5)),
        manual=(250, 500, 750),
        paper_bo=None,
        bounds=((150, 350), (400, 600), (650, 850)),
        length_scales=(40.0, 40.0, 40.0),
        ucb_lambda=2.0,
        learning_rate=3e-4,
    ),
}

EVAL_SETS = {
    "easy": _set("easy", ((-10.0, 0.0, 0.0),), "calm: no wind, no turbulence"),
    "hard": _set("hard", grid((-10.0,), WIND, TURBULENCE),
                 "wind x turbulence grid, 5 x 5, up to (20, 2)"),
    **{f"bucket{i + 1}": _set(f"bucket{i + 1}", ((-10.0, WIND[i], TURBULENCE[i]),),
                              f"wind level {i + 1} of 5") for i in range(5)},
}

FAMILY = EnvFamily(
    name="lunar-lander",
    description="Gymnasium's LunarLander (continuous), calm to windy",
    factory=make_lander,
    apply="rebuild",
    params=(
        Param("gravity", -11.99, -0.01, -10.0, "gravity (m/s², negative)"),
        Param("wind_power", 0.0, 20.0, 15.0, "side wind strength"),
        Param("turbulence_power", 0.0, 2.0, 1.5, "rotational turbulence strength"),
    ),
    settings=SETTINGS,
    eval_sets=EVAL_SETS,
    setting_sets={"wind": SettingSets("easy", "hard", tuple(f"bucket{i + 1}" for i in range(5)))},
    default_setting="wind",
    obs_types=("state",),
    # The env keeps Gymnasium's limit of 1000 steps, and a lander's episodes vary in length
    # (a crash ends one early): the curricula count timesteps, so that each stage keeps its
    # share of the run. The budget in timesteps is train.episodes x env.max_steps /
    # env.frame_skip: here max_steps is the nominal episode length that sizes it.
    time_limit="own",
    presets={
        "smoke": {"setting": "wind", "env": {"frame_skip": 1, "max_steps": 100},
                  "train": {"unit": "timesteps"}},
    },
    # quick, benchmark and gate: their study design with these PPO settings and this budget
    # (the measured lander study of docs/results.md ran quick with them). 800 nominal
    # episodes of 250 steps: 200,000 timesteps per run, where PPO-Default's training return
    # rises from about -190 to +20.
    ppo={"n_steps": 1024, "batch_size": 64, "n_epochs": 4, "learning_rate": 3e-4,
         "curriculum_learning_rate": 3e-4, "ent_coef": 0.01, "gamma": 0.999,
         "net_arch": [64, 64], "log_std_init": -0.5},
    budget={"env": {"frame_skip": 1, "max_steps": 250},
            "train": {"episodes": 800, "eval_every": 100, "checkpoint_every": 100,
                      "unit": "timesteps"}},
    # the sd of a seed's paired difference measured in that study (docs/results.md)
    detect_sd=87.1,
)
