"""What each scheme of the final comparison trains: its curriculum and learning rate.

The schemes themselves (names, labels, whether searched, how episodes are drawn, styles) are
declared once, in :mod:`bocurriculum.schemes`. Every scheme trains the same PPO, with the same
budget, on the same final training seeds, and is tested on the same paired episodes; they
differ only in which environments the agent sees.

``uniform`` (the stages) is the default domain randomization: it draws exactly the
environments the curricula use, so it isolates the effect of their *order*; ``uniform-box``
also trains between them. ``default`` uses ``ppo.learning_rate``; every other scheme uses the
curriculum learning rate (``ppo.curriculum_learning_rate`` or the setting's), as the paper's
curricula do, so that the schemes differ in their environments only.
"""

from __future__ import annotations

from collections.abc import Callable

from bocurriculum.config import StudyConfig
from bocurriculum.curriculum import SAMPLINGS, Curriculum
from bocurriculum.errors import ConfigError
from bocurriculum.schemes import SCHEMES, scheme_label  # noqa: F401 - re-exported


def default_curriculum(cfg: StudyConfig) -> Curriculum:
    """PPO-Default trains on the default environment: the setting's first (easiest) stage
    (CarRacing: kappa 0.31, p 0.05; p 0 in the turn-rate setting, which has no obstacles)."""
    return Curriculum.constant(dict(cfg.setting_obj.stages[0]), cfg.train.episodes)


def curriculum_lr(cfg: StudyConfig) -> float:
    return cfg.ppo.curriculum_learning_rate or cfg.setting_obj.learning_rate


def _manual(cfg: StudyConfig, setting, stages) -> Curriculum:
    return setting.manual_curriculum(cfg.train.episodes)


def _paper_bo(cfg: StudyConfig, setting, stages) -> Curriculum:
    """The paper's published BO pick, scaled like the manual curriculum."""
    if setting.paper_bo is None:
        raise ConfigError(
            f"scheme 'paper-bo': setting {setting.name!r} has no published BO curriculum; "
            f"drop paper-bo from study.schemes or use a setting of the paper")
    return setting.curriculum(setting.paper_bo).scaled(cfg.train.episodes)


def _hard(cfg: StudyConfig, setting, stages) -> Curriculum:
    return Curriculum.constant(stages[-1], cfg.train.episodes)


def _reverse(cfg: StudyConfig, setting, stages) -> Curriculum:
    manual = setting.manual_curriculum(cfg.train.episodes)
    return Curriculum.from_changepoints(manual.changepoints, stages[::-1], cfg.train.episodes)


#: The curricula of the fixed ``sequence`` schemes other than ``default``: ``(cfg, setting,
#: the setting's stages) -> Curriculum``. Searched schemes train at their search's point and
#: drawn schemes on every stage (:func:`scheme_curriculum`), so they need no recipe.
RECIPES: dict[str, Callable[..., Curriculum]] = {
    "manual": _manual, "paper-bo": _paper_bo, "hard": _hard, "reverse": _reverse}


def scheme_curriculum(cfg: StudyConfig, scheme: str, point: list[int] | None = None
                      ) -> tuple[Curriculum, float]:
    """The curriculum and learning rate of ``scheme``; ``point`` (the point its search chose,
    in ``search.space``) is needed by the searched schemes (``bo``, ``random``) and refused by
    the others."""
    if scheme not in SCHEMES:
        raise ConfigError(f"scheme must be one of {list(SCHEMES)}; got {scheme!r}")
    spec = SCHEMES[scheme]
    if spec.searched != (point is not None):
        raise ValueError(f"scheme {scheme!r} " + (
            "needs the point its search chose" if spec.searched else "takes no point"))
    if scheme == "default":
        return default_curriculum(cfg), cfg.ppo.learning_rate
    setting = cfg.setting_obj
    budget = cfg.train.episodes
    stages = [dict(s) for s in setting.stages]
    if spec.searched:
        curriculum = cfg.search_space.curriculum(point)
    elif spec.sampling != "sequence":
        curriculum = Curriculum.drawn(stages, budget, spec.sampling)
    else:
        curriculum = RECIPES[scheme](cfg, setting, stages)
    return curriculum, curriculum_lr(cfg)


assert {n for n, s in SCHEMES.items() if s.sampling == "sequence" and not s.searched} == {
    "default", *RECIPES}, "every fixed sequence scheme has a recipe"
assert all(s.sampling in SAMPLINGS for s in SCHEMES.values())
