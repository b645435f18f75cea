"""The scheme registry: every scheme of the final comparison, declared once.

A scheme is what one arm of the comparison trains on. Each entry says its report label,
whether it trains at a point a search chose, how its episodes pick their stage (the
curriculum's ``sampling``), and its colour and marker in every figure. The configuration
validates ``study.schemes`` against it, the study builds each scheme's curriculum from it
(:func:`bocurriculum.study.schemes.scheme_curriculum`), the CLI lists it, and the report takes
labels, order and style from it. The registry's order is the report's order.

Adding a scheme: one :class:`SchemeSpec` entry here; a scheme with changepoints of its own (not
a search's, not drawn per episode) also needs its recipe in
:data:`bocurriculum.study.schemes.RECIPES`; a new way of drawing episodes, a sampler class in
:mod:`bocurriculum.curriculum.schedule`.

This module imports nothing from the package, so that every layer may read it.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SchemeSpec:
    """One scheme of the final comparison."""

    name: str
    label: str
    """Its name in the report's tables and figures."""
    trains_on: str
    """What its agent sees, in a phrase (the docs' table, ``presets show``)."""
    color: str
    """Its colour in every figure: the paper's three keep the paper's colours, every other
    scheme has its own."""
    marker: str
    """Its marker in every figure (curves that overlap stay apart)."""
    searched: bool = False
    """Trained at the point a search chose (``bo``, ``random``)."""
    sampling: str = "sequence"
    """How each episode's stage is chosen: ``sequence`` (by changepoints), or drawn per
    episode: ``uniform`` (a stage), ``box`` (each parameter in the stages' box),
    ``learning-progress`` or ``plr`` (Syllabus's automatic curricula)."""


_SPECS = (
    SchemeSpec("default", "PPO-Default", "the default environment (kappa 0.31, p 0.05)",
               "#7f7f7f", "o"),
    SchemeSpec("manual", "Manual curriculum",
               "the setting's stages at the authors' changepoints", "#1f77b4", "s"),
    SchemeSpec("paper-bo", "Paper's BO curriculum",
               "the stages at the changepoints the paper's BO published", "#17becf", "P"),
    SchemeSpec("bo", "BO curriculum", "the stages at the point the BO search chose",
               "#d62728", "^", searched=True),
    SchemeSpec("random", "Random search", "the stages at the point random search chose",
               "#ff7f0e", "v", searched=True),
    SchemeSpec("uniform", "Domain randomization (stages)", "a uniformly drawn stage every episode",
               "#2ca02c", "D", sampling="uniform"),
    SchemeSpec("uniform-box", "Domain randomization (box)",
               "every parameter uniform in the stages' box", "#bcbd22", "d", sampling="box"),
    SchemeSpec("hard", "Hard only", "the last (hardest) stage only", "#9467bd", "X"),
    SchemeSpec("reverse", "Reversed curriculum", "the manual changepoints, stages hard to easy",
               "#8c564b", "<"),
    SchemeSpec("syllabus-lp", "Syllabus: learning progress",
               "Syllabus's learning-progress curriculum", "#e377c2", ">",
               sampling="learning-progress"),
    SchemeSpec("syllabus-plr", "Syllabus: PLR", "Syllabus's prioritized level replay",
               "#000000", "*", sampling="plr"),
)

#: name -> spec, in the report's order.
SCHEMES: dict[str, SchemeSpec] = {s.name: s for s in _SPECS}
SCHEME_NAMES: tuple[str, ...] = tuple(SCHEMES)
#: The schemes a study compares unless told otherwise (what the quick preset affords).
DEFAULT_SCHEMES = ("default", "manual", "bo")
#: Colours of curves that are not a scheme (a second BO space, a user's label).
OTHER_COLORS = ("#393b79", "#637939", "#8c6d31", "#843c39", "#7b4173", "#3182bd")

assert len({s.color for s in _SPECS}) == len(_SPECS), "every scheme has its own colour"
assert set(DEFAULT_SCHEMES) <= set(SCHEMES)


def scheme_label(name: str) -> str:
    """The report's name of a scheme (the name itself for one not in the registry)."""
    return SCHEMES[name].label if name in SCHEMES else name
