"""Curriculum settings: which parameters change, their stages, the manual and published BO
changepoints, the BO bounds and hyperparameters (the search spaces over them:
:mod:`bocurriculum.curriculum.spaces`). Each env family declares its own settings (CarRacing's
are the paper's: ``bocurriculum.families.carracing``).

All changepoints of a setting are for its reference budget of ``PAPER_EPISODES`` episodes;
presets with a smaller budget scale them (and the bounds and length scales) proportionally.
"""

from __future__ import annotations

from dataclasses import dataclass

from bocurriculum.curriculum.core import Curriculum

PAPER_EPISODES = 1000


@dataclass(frozen=True)
class Setting:
    """One curriculum setting: its stages (parameter points, easy to hard), the manual
    changepoints (and the paper's BO ones, or None), the BO box and hyperparameters."""

    name: str
    stages: tuple[dict, ...]
    manual: tuple[int, ...]
    paper_bo: tuple[int, ...] | None
    bounds: tuple[tuple[int, int], ...]
    length_scales: tuple[float, ...]
    ucb_lambda: float
    learning_rate: float
    warmup: tuple[tuple[int, ...], ...] | None = None

    def curriculum(self, changepoints, budget: int = PAPER_EPISODES) -> Curriculum:
        """The curriculum with ``changepoints`` given for ``budget`` episodes."""
        return Curriculum.from_changepoints(list(changepoints), list(self.stages), budget)

    def manual_curriculum(self, budget: int = PAPER_EPISODES) -> Curriculum:
        return self.curriculum(self.manual).scaled(budget)

    def scaled_bounds(self, budget: int) -> list[tuple[int, int]]:
        """The BO bounds for ``budget`` episodes; a range that rounds to a single value is
        widened to two (tiny budgets such as the smoke preset's)."""
        f = budget / PAPER_EPISODES
        out = []
        for lo, hi in self.bounds:
            lo_s, hi_s = round(lo * f), round(hi * f)
            out.append((lo_s, max(hi_s, lo_s + 1)))
        return out

    def scaled_length_scales(self, budget: int) -> list[float]:
        return [ls * budget / PAPER_EPISODES for ls in self.length_scales]
