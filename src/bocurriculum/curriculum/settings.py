"""Curriculum settings: which parameters change, their stages, the manual and published BO
changepoints, the BO bounds and hyperparameters, and the search spaces over them. Each env
family declares its own settings (CarRacing's are the paper's: ``bocurriculum.envs.family``).

All changepoints of a setting are for its reference budget of ``PAPER_EPISODES`` episodes;
presets with a smaller budget scale them (and the bounds and length scales) proportionally.
"""

from __future__ import annotations

from dataclasses import dataclass

from bocurriculum.curriculum.core import Curriculum
from bocurriculum.errors import ConfigError

PAPER_EPISODES = 1000
#: The search spaces (``search.space``): the paper's box of changepoints, or every schedule of
#: the setting's stages (each stage's share of the budget, on the simplex).
SPACES = ("changepoints", "fractions")
#: The Matern length scale of the fractions space, as a share of the budget per coordinate
#: (the paper's 20-26 episodes are about a fifth of its box's 100-episode ranges; the
#: fractions space spans the whole budget).
FRACTIONS_LENGTH_SCALE = 0.2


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

    # ------------------------------------------------------------ search spaces
    #
    # The fractions space holds every schedule of the stages in order: stage i gets a share
    # of the budget, any share may be 0 (the first stage included), so it contains
    # PPO-Default (all on the first stage), hard-only (all on the last), the manual
    # curriculum and the paper's box. Its points are the cumulative ends c_1 <= ... <= c_k
    # (in episodes, 0..budget), stored for the optimiser, which searches strictly increasing
    # integer vectors, as u_i = c_i + (i - 1): u is strictly increasing exactly when c is
    # non-decreasing. A share of 0 drops its stage.

    def space_bounds(self, space: str, budget: int) -> list[tuple[int, int]]:
        """The optimiser's box of ``space`` for ``budget`` episodes."""
        _check_space(space)
        if space == "changepoints":
            return self.scaled_bounds(budget)
        return [(i, budget + i) for i in range(len(self.stages) - 1)]

    def space_length_scales(self, space: str, budget: int) -> list[float]:
        """The GP's length scales in ``space`` for ``budget`` episodes."""
        _check_space(space)
        if space == "changepoints":
            return self.scaled_length_scales(budget)
        return [FRACTIONS_LENGTH_SCALE * budget] * (len(self.stages) - 1)

    def space_curriculum(self, space: str, point, budget: int) -> Curriculum:
        """The curriculum of an optimiser ``point`` of ``space`` (a changepoint vector, or a
        fractions point: see :meth:`to_fractions`)."""
        _check_space(space)
        if space == "changepoints":
            return self.curriculum(point, budget=budget)
        ends = [int(u) - i for i, u in enumerate(point)]
        k = len(self.stages) - 1
        if len(ends) != k or any(not 0 <= c <= budget for c in ends) or ends != sorted(ends):
            raise ConfigError(
                f"a fractions point of setting {self.name!r} is {k} strictly increasing "
                f"integers u_i = c_i + i (c non-decreasing in [0, {budget}]); got {list(point)}")
        bounds = [0, *ends, budget]
        kept = [(bounds[i], self.stages[i]) for i in range(len(self.stages))
                if bounds[i + 1] > bounds[i]]
        return Curriculum.from_changepoints([b for b, _ in kept[1:]], [p for _, p in kept],
                                            budget)

    def to_fractions(self, ends) -> list[int]:
        """The fractions point of the stage ends ``c_1 <= ... <= c_k`` (episodes): e.g. the
        manual changepoints, ``[budget] * k`` for PPO-Default, ``[0] * k`` for hard-only."""
        return [int(c) + i for i, c in enumerate(ends)]

    def fractions_warmup(self, n: int, budget: int) -> list[list[int]]:
        """``n`` warm-up points of the fractions space, spread over the simplex of shares:
        the equal shares first, then for each stage (the last first) the schedule that gives
        it 5/8 of the budget and the others 1/8 each, then (beyond ``1 + stages`` points)
        scrambled Sobol points with a fixed seed, each sorted into stage ends (a uniform
        point of the ordered region is a uniform schedule). The box's diagonal, the
        changepoint space's design, would only give two-stage schedules here."""
        k = len(self.stages)
        shares = [[1.0 / k] * k]
        for heavy in reversed(range(k)):
            shares.append([5 / 8 if i == heavy else 3 / 8 / (k - 1) for i in range(k)])
        points: list[list[int]] = []

        def add(ends: list[float]) -> None:
            p = self.to_fractions([min(max(round(c), 0), budget) for c in ends])
            if p not in points and p == sorted(set(p)):
                points.append(p)

        for sh in shares:
            if len(points) == n:
                return points
            cum = [sum(sh[: i + 1]) * budget for i in range(k - 1)]
            add(cum)
        from scipy.stats import qmc

        sobol = qmc.Sobol(k - 1, scramble=True, seed=0)
        while len(points) < n:
            for u in sobol.random(8):
                if len(points) < n:
                    add(sorted(float(v) * budget for v in u))
        return points

    def shares(self, space: str, point, budget: int) -> list[float]:
        """Each stage's share of the budget under ``point`` (empty stages 0)."""
        _check_space(space)
        ends = (list(point) if space == "changepoints"
                else [int(u) - i for i, u in enumerate(point)])
        bounds = [0, *ends, budget]
        return [(bounds[i + 1] - bounds[i]) / budget for i in range(len(self.stages))]


def _check_space(space: str) -> None:
    if space not in SPACES:
        raise ConfigError(f"search.space must be one of {list(SPACES)}; got {space!r}")
