"""The schemes of the final comparison: what each one trains, and its name in the report.

Every scheme trains the same PPO, with the same budget, on the same final training seeds, and
is tested on the same paired episodes. They differ only in which environments the agent sees:

=============== ==================================== ===============================================
name            report label                          trains on
=============== ==================================== ===============================================
default         PPO-Default                           the default environment (kappa 0.31, p 0.05)
manual          Manual curriculum                     the setting's stages at the authors' changepoints
paper-bo        Paper's BO curriculum                 the stages at the changepoints the paper's BO published
bo              BO curriculum                         the stages at the changepoints the BO search chose
random          Random search                         the stages at the changepoints random search chose
uniform         Domain randomization (stages)         a uniformly drawn stage every episode
uniform-box     Domain randomization (box)            every parameter uniform in the stages' box
hard            Hard only                             the last (hardest) stage only
reverse         Reversed curriculum                   the manual changepoints, stages hard to easy
syllabus-lp     Syllabus: learning progress           Syllabus's learning-progress curriculum
syllabus-plr    Syllabus: PLR                         Syllabus's prioritized level replay
=============== ==================================== ===============================================

``uniform`` (the stages) is the default domain randomization: it draws exactly the
environments the curricula use, so it isolates the effect of their *order*; ``uniform-box``
also trains between them. ``default`` uses ``ppo.learning_rate``; every other scheme uses the
curriculum learning rate (``ppo.curriculum_learning_rate`` or the setting's), as the paper's
curricula do, so that the schemes differ in their environments only.
"""

from __future__ import annotations

from dataclasses import dataclass

from bocurriculum.config import DEFAULT_SCHEMES, SCHEME_LABELS, SCHEME_NAMES, StudyConfig
from bocurriculum.curriculum import DEFAULT_PARAMS, Curriculum, get_setting
from bocurriculum.errors import ConfigError


@dataclass(frozen=True)
class Scheme:
    """One scheme: its name, its report label, and whether it needs a searched point."""

    name: str
    searched: bool = False
    """Trained at the changepoints a search chose (``bo``, ``random``)."""

    @property
    def label(self) -> str:
        return SCHEME_LABELS[self.name]


SCHEMES: dict[str, Scheme] = {n: Scheme(n, searched=n in ("bo", "random")) for n in SCHEME_NAMES}
assert set(DEFAULT_SCHEMES) <= set(SCHEMES)

_SAMPLING = {"uniform": "uniform", "uniform-box": "box", "syllabus-lp": "learning-progress",
             "syllabus-plr": "plr"}


def scheme_label(name: str) -> str:
    """The report's name of a scheme (the name itself for an unknown one)."""
    return SCHEMES[name].label if name in SCHEMES else name


def default_curriculum(cfg: StudyConfig) -> Curriculum:
    """PPO-Default trains on the default environment: kappa 0.31, p 0.05 (kappa 0.31 and p 0
    in the turn-rate setting, whose environments have no obstacles)."""
    params = dict(DEFAULT_PARAMS)
    if cfg.setting == "turn_rate":
        params["obstacle_prob"] = 0.0
    return Curriculum.constant(params, cfg.train.episodes)


def curriculum_lr(cfg: StudyConfig) -> float:
    return cfg.ppo.curriculum_learning_rate or get_setting(cfg.setting).learning_rate


def scheme_curriculum(cfg: StudyConfig, scheme: str, point: list[int] | None = None
                      ) -> tuple[Curriculum, float]:
    """The curriculum and learning rate of ``scheme``; ``point`` (the chosen changepoints) is
    needed by the searched schemes (``bo``, ``random``) and refused by the others."""
    if scheme not in SCHEMES:
        raise ConfigError(f"scheme must be one of {list(SCHEMES)}; got {scheme!r}")
    if SCHEMES[scheme].searched != (point is not None):
        raise ValueError(f"scheme {scheme!r} " + (
            "needs the changepoints its search chose" if SCHEMES[scheme].searched
            else "takes no changepoints"))
    setting = get_setting(cfg.setting)
    budget = cfg.train.episodes
    stages = [dict(s) for s in setting.stages]
    if scheme == "default":
        return default_curriculum(cfg), cfg.ppo.learning_rate
    if scheme == "manual":
        curriculum = setting.manual_curriculum(budget)
    elif scheme == "paper-bo":  # the paper's published pick, scaled like the manual one
        curriculum = setting.curriculum(setting.paper_bo).scaled(budget)
    elif scheme in ("bo", "random"):
        curriculum = setting.space_curriculum(cfg.search.space, point, budget)
    elif scheme == "hard":
        curriculum = Curriculum.constant(stages[-1], budget)
    elif scheme == "reverse":
        manual = setting.manual_curriculum(budget)
        curriculum = Curriculum.from_changepoints(manual.changepoints, stages[::-1], budget)
    else:
        curriculum = Curriculum.drawn(stages, budget, _SAMPLING[scheme])
    return curriculum, curriculum_lr(cfg)
