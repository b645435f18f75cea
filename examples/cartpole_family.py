"""Bring your own environment: a family for CartPole with a curriculum over its pole.

CartPole's pole length and push force are attributes of the env, not constructor
arguments, so this family passes them at every reset (``apply="reset"``): the env below
reads them from ``reset(options=...)``. CartPole has discrete actions (push left or right),
which the package's PPO and evaluation handle as they do continuous ones.

Run a seconds-long study with it from the repository root::

    bocurriculum run --family examples/cartpole_family.py:FAMILY --preset smoke --out runs/cartpole

or put ``[env] family = "examples/cartpole_family.py:FAMILY"`` (or ``"mypkg.envs:FAMILY"``
for a module on the import path) in a config file. Nothing here is specific to CartPole but
the numbers: copy the file and change them for your environment.
"""

from __future__ import annotations

from gymnasium.envs.classic_control.cartpole import CartPoleEnv

from bocurriculum.curriculum import Setting
from bocurriculum.evaluation import EvalSet, SettingSets, grid
from bocurriculum.families import EnvFamily, Param

NAMES = ("pole_length", "force")


class VariableCartPole(CartPoleEnv):
    """CartPole whose half pole length and push force are set by ``reset(options=...)``."""

    def reset(self, *, seed=None, options=None):
        options = dict(options or {})
        if "pole_length" in options:
            self.length = float(options.pop("pole_length"))
            self.polemass_length = self.masspole * self.length
        if "force" in options:
            self.force_mag = float(options.pop("force"))
        return super().reset(seed=seed, options=options or None)


def make_cartpole(**kwargs):
    """The env. No time limit of its own: the package ends every episode after the nominal
    ``env.max_steps // env.frame_skip`` steps that size a run's budget (``time_limit =
    "package"``, the default; the smoke preset below: 50)."""
    return VariableCartPole(**kwargs)


def _set(name, points, description=""):
    return EvalSet(name, NAMES, points, description)


LENGTHS = (0.5, 0.8, 1.1, 1.4, 1.7)
FORCES = (10.0, 8.5, 7.0, 5.5, 4.0)

FAMILY = EnvFamily(
    name="cartpole-length",
    description="CartPole with a longer pole and a weaker push, stage by stage",
    factory=make_cartpole,
    apply="reset",
    params=(
        Param("pole_length", 0.1, 3.0, 0.5, "half the pole's length (m)"),
        Param("force", 1.0, 20.0, 10.0, "the push force (N)"),
    ),
    settings={
        "pole": Setting(
            name="pole",
            stages=tuple({"pole_length": k, "force": f} for k, f in zip(LENGTHS[:4], FORCES[:4])),
            manual=(250, 500, 750),  # changepoints for 1000 episodes, scaled to the budget
            paper_bo=None,
            bounds=((150, 350), (400, 600), (650, 850)),
            length_scales=(40.0, 40.0, 40.0),
            ucb_lambda=2.0,
            learning_rate=3e-4,
        ),
    },
    eval_sets={
        "easy": _set("easy", ((0.5, 10.0),), "the default CartPole"),
        "hard": _set("hard", grid(LENGTHS, FORCES), "length x force grid, 5 x 5"),
        **{f"bucket{i + 1}": _set(f"bucket{i + 1}", ((LENGTHS[i], FORCES[i]),))
           for i in range(5)},
    },
    setting_sets={"pole": SettingSets("easy", "hard", tuple(f"bucket{i + 1}" for i in range(5)))},
    default_setting="pole",
    presets={"smoke": {"setting": "pole", "env": {"frame_skip": 1, "max_steps": 50}}},
)
