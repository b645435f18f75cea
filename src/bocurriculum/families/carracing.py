"""The CarRacing family: the paper's environment, its settings and evaluation sets.

CarRacing with rectangular obstacles (probability ``obstacle_prob`` per road tile) and a
variable track turn rate (``turn_rate``, kappa). Its parameters reach the env through
``reset(options=...)``. The settings and sets are the paper's (``shared/notes``) and one of
this package's (``harder``: the stages extended to turn rate 0.9 and obstacle probability 0.2).

The env itself (physics, track, obstacles, sensors, renderer) is :mod:`bocurriculum.envs`,
which imports nothing of the package above its errors; this declaration stands beside the
lander's, and its part of the report (Table I, Figure 1) is :mod:`bocurriculum.report.carracing`,
named by ``report`` and loaded only when a report is built.
"""

from __future__ import annotations

import math

from bocurriculum.curriculum.settings import Setting
from bocurriculum.envs import ENV_ID
from bocurriculum.envs.params import PARAM_RANGES
from bocurriculum.evaluation.sets import EvalSet, SettingSets, grid
from bocurriculum.families.base import EnvFamily, Metric, Param

NAMES = ("turn_rate", "obstacle_prob")
DEFAULT_PARAMS = {"turn_rate": 0.31, "obstacle_prob": 0.05}


def _both(k, p):
    return {"turn_rate": k, "obstacle_prob": p}


SETTINGS: dict[str, Setting] = {
    "both": Setting(
        name="both",
        stages=(_both(0.31, 0.05), _both(0.41, 0.07), _both(0.51, 0.09), _both(0.61, 0.11)),
        manual=(198, 396, 775),
        paper_bo=(161, 418, 737),
        bounds=((150, 250), (330, 450), (730, 830)),
        length_scales=(19.9, 26.5, 21.15),
        ucb_lambda=1.9,
        learning_rate=2e-4,
        warmup=((158, 334, 735), (178, 365, 748), (198, 396, 775), (218, 427, 795),
                (238, 442, 820)),
    ),
    "turn_rate": Setting(
        name="turn_rate",
        stages=tuple(_both(k, 0.0) for k in (0.31, 0.41, 0.51, 0.61)),
        manual=(230, 460, 756),
        paper_bo=(239, 442, 711),
        bounds=((150, 250), (360, 460), (660, 760)),
        length_scales=(19.9, 26.5, 21.15),
        ucb_lambda=2.0,
        learning_rate=2.5e-4,
    ),
    "obstacles": Setting(
        name="obstacles",
        stages=tuple(_both(0.31, p) for p in (0.05, 0.07, 0.09, 0.11)),
        manual=(120, 240, 660),
        paper_bo=(101, 238, 670),
        bounds=((100, 150), (220, 260), (630, 700)),
        length_scales=(19.9, 26.5, 21.15),
        ucb_lambda=3.1,
        learning_rate=4.75e-4,
    ),
    # Not the paper's: the "both" setting with its stages extended to turn rate 0.9 and
    # obstacle probability 0.2 (issue 20's harder target), the paper's manual changepoints,
    # bounds and hyperparameters. The paper published no BO curriculum for it.
    "harder": Setting(
        name="harder",
        stages=(_both(0.31, 0.05), _both(0.50, 0.10), _both(0.70, 0.15), _both(0.90, 0.20)),
        manual=(198, 396, 775),
        paper_bo=None,
        bounds=((150, 250), (330, 450), (730, 830)),
        length_scales=(19.9, 26.5, 21.15),
        ucb_lambda=1.9,
        learning_rate=2e-4,
    ),
}

H_KAPPA = (0.31, 0.41, 0.51, 0.61, 0.71)
H_P = (0.05, 0.07, 0.09, 0.11, 0.13)
#: The ``harder`` setting's levels (not the paper's): turn rate to 0.9, obstacles to 0.2.
X_KAPPA = (0.31, 0.46, 0.60, 0.75, 0.90)
X_P = (0.05, 0.09, 0.125, 0.16, 0.20)


def _set(name, points, description=""):
    return EvalSet(name, NAMES, points, description)


EVAL_SETS: dict[str, EvalSet] = {
    "easy": _set("easy", ((0.31, 0.05),), "the default environment (0.31, 0.05)"),
    "hard": _set("hard", grid(H_KAPPA, H_P), "kappa x p grid, 5 x 5, drawn per episode"),
    **{f"bucket{i + 1}": _set(f"bucket{i + 1}", ((H_KAPPA[i], H_P[i]),),
                              f"difficulty level {i + 1} of 5") for i in range(5)},
    "kappa_easy": _set("kappa_easy", ((0.31, 0.0),), "appendix: kappa 0.31, no obstacles"),
    "kappa_hard": _set("kappa_hard", grid(H_KAPPA, (0.0,)), "appendix: kappa alone, p = 0"),
    "p_easy": _set("p_easy", ((0.31, 0.05),), "appendix: p 0.05, kappa 0.31"),
    "p_hard": _set("p_hard", grid((0.31,), H_P), "appendix: p alone, kappa = 0.31"),
    **{f"kappa_bucket{i + 1}": _set(f"kappa_bucket{i + 1}", ((H_KAPPA[i], 0.0),))
       for i in range(5)},
    **{f"p_bucket{i + 1}": _set(f"p_bucket{i + 1}", ((0.31, H_P[i]),)) for i in range(5)},
    "x_easy": _set("x_easy", ((0.31, 0.05),), "harder: the default environment"),
    "x_hard": _set("x_hard", grid(X_KAPPA, X_P), "harder: kappa x p grid to (0.9, 0.2)"),
    **{f"x_bucket{i + 1}": _set(f"x_bucket{i + 1}", ((X_KAPPA[i], X_P[i]),),
                                f"harder: difficulty level {i + 1}") for i in range(5)},
}
BUCKETS = tuple(f"bucket{i + 1}" for i in range(5))

SETTING_SETS = {
    "both": SettingSets("easy", "hard", BUCKETS),
    "turn_rate": SettingSets(
        "kappa_easy", "kappa_hard", tuple(f"kappa_bucket{i + 1}" for i in range(5))),
    "obstacles": SettingSets("p_easy", "p_hard", tuple(f"p_bucket{i + 1}" for i in range(5))),
    "harder": SettingSets("x_easy", "x_hard", tuple(f"x_bucket{i + 1}" for i in range(5))),
}


def _collision_ratio(m):
    return m["collisions"] / m["obstacles"] if m["obstacles"] else math.nan


def _grass_fraction(m):
    return m["grass_steps"] / m["steps"] if m["steps"] else 0.0


#: The per-episode metrics (from the env's last info), in the episode logs' column order.
METRICS = (
    Metric("tiles_visited", "int"), Metric("tiles_total", "int", summary=""),
    Metric("obstacles", "int", summary=""), Metric("collisions", "int"),
    Metric("grass_steps", "int", summary=""), Metric("steps", "int", summary=""),
    Metric("lap_complete", "bool", summary="lap_rate"),
    Metric("collision_ratio", derive=_collision_ratio, finite_only=True),
    Metric("grass_fraction", derive=_grass_fraction),
)


def _lap_fraction(info) -> float:
    """Syllabus's success of an episode so far: the fraction of the track's tiles visited."""
    total = info.get("tiles_total") or 0
    return float(info.get("tiles_visited", 0)) / total if total else 0.0


def _env_options(env) -> dict:
    return {"obs_type": env.obs_type, "frame_skip": env.frame_skip,
            "solid_obstacles": env.options["solid_obstacles"], "max_steps": env.max_steps}


def _preload(env) -> tuple[str, ...]:
    """The env, and its renderer only where the agent sees pixels: compiling the renderer's
    kernels takes ~20 s where Numba's cache is cold (a fresh install), in every study."""
    return ("bocurriculum.envs.car_racing",
            *(("bocurriculum.envs.render",) if env.obs_type == "pixels" else ()))


FAMILY = EnvFamily(
    name="carracing",
    description="CarRacing with obstacles and a variable turn rate (the paper's)",
    env_id=ENV_ID,
    params=(
        Param("turn_rate", *PARAM_RANGES["turn_rate"], DEFAULT_PARAMS["turn_rate"],
              "kappa, the track's turn rate (rad per track step)"),
        Param("obstacle_prob", *PARAM_RANGES["obstacle_prob"], DEFAULT_PARAMS["obstacle_prob"],
              "p, the probability of an obstacle per road tile"),
    ),
    settings=SETTINGS,
    eval_sets=EVAL_SETS,
    setting_sets=SETTING_SETS,
    apply="reset",
    metrics=METRICS,
    validation_metrics=("tiles_visited", "collisions", "lap_rate"),
    env_options=_env_options,
    # obstacles the car bumps into instead of passing through (the paper: pass through)
    options={"solid_obstacles": False},
    obs_types=("pixels", "state"),
    default_setting="both",
    rng_attrs=("_obstacle_rng",),
    report="bocurriculum.report.carracing:REPORT",  # Table I and Figure 1
    task_completion=_lap_fraction,
    unwrap=True,  # it checks its own actions and keeps its own time limit
    time_limit="own",  # env.max_steps physics steps (env_options)
    renders=True,  # the fast renderer (probing it would compile it at every study's start)
    preload=_preload,
)


def episode_result(seed: int, turn_rate: float, obstacle_prob: float, episode_return: float,
                   length: int, **info):
    """A CarRacing :class:`~bocurriculum.evaluation.EpisodeResult` from its values as the
    env's last ``info`` gives them (``steps``, ``tiles_visited``, ``tiles_total``,
    ``obstacles``, ``collisions``, ``grass_steps``, ``lap_complete``); the derived metrics
    are computed as in an evaluation."""
    from bocurriculum.evaluation.metrics import EpisodeResult

    return EpisodeResult(seed=seed, psi=(("turn_rate", float(turn_rate)),
                                         ("obstacle_prob", float(obstacle_prob))),
                         episode_return=float(episode_return), length=int(length),
                         metrics=tuple(FAMILY.episode_metrics(info).items()))
