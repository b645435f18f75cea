"""Search spaces: how the optimiser's integer points map to a setting's curricula.

The optimiser (:mod:`bocurriculum.search`) searches strictly increasing integer vectors in a
box; a space says which box, which length scales, which warm-up points, and which curriculum a
point stands for. Two spaces (``search.space``):

- ``changepoints`` (:class:`ChangepointSpace`): the paper's box of changepoints around the
  manual curriculum, every stage always trained;
- ``fractions`` (:class:`FractionsSpace`): every schedule of the setting's stages in order, a
  stage's share of the budget possibly 0, so it holds PPO-Default, hard-only and the manual
  curriculum as points.

A study chooses its space once (``StudyConfig.search_space``, through :func:`search_space`);
nothing else branches on the space's name.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from bocurriculum.curriculum.core import Curriculum
from bocurriculum.curriculum.settings import PAPER_EPISODES, Setting
from bocurriculum.errors import ConfigError

#: The Matern length scale of the fractions space, as a share of the budget per coordinate
#: (the paper's 20-26 episodes are about a fifth of its box's 100-episode ranges; the
#: fractions space spans the whole budget).
FRACTIONS_LENGTH_SCALE = 0.2


@dataclass(frozen=True)
class SearchSpace:
    """A setting's curricula for a budget of ``budget`` episodes, as the optimiser's points.

    A point has one integer per changepoint of the setting (``len(stages) - 1``); a space maps
    it to the stage ends ``c_1 <= ... <= c_k`` (:meth:`ends`, in episodes) and so to a
    curriculum (:meth:`curriculum`).
    """

    setting: Setting
    budget: int

    #: the space's name in ``search.space``
    name: ClassVar[str] = ""
    #: the fixed schemes whose curricula are points of this space (a race's incumbents)
    incumbents: ClassVar[tuple[str, ...]] = ()
    #: what a point is, for a table's column head
    point_label: ClassVar[str] = ""
    #: what the study's plan adds after the bounds ("" for nothing)
    description: ClassVar[str] = ""

    @property
    def dim(self) -> int:
        """The number of coordinates of a point (the setting's changepoints)."""
        return len(self.setting.stages) - 1

    def bounds(self) -> list[tuple[int, int]]:
        """The optimiser's box."""
        raise NotImplementedError

    def length_scales(self) -> list[float]:
        """The GP's Matern length scales, one per coordinate (episodes)."""
        raise NotImplementedError

    def warmup(self, n: int) -> list[list[int]]:
        """The ``n`` points the search trains before its GP proposes any."""
        raise NotImplementedError

    def ends(self, point) -> list[int]:
        """The stage ends ``c_1 <= ... <= c_k`` (episodes) of ``point``."""
        raise NotImplementedError

    def point_of(self, scheme: str) -> list[int]:
        """The point of fixed scheme ``scheme``'s curriculum (one of :attr:`incumbents`)."""
        if scheme not in self.incumbents:
            raise ConfigError(f"scheme {scheme!r} is not a point of the {self.name} space; it "
                              f"holds {list(self.incumbents)}")
        k = self.dim
        ends = {"manual": list(self.setting.manual_curriculum(self.budget).changepoints),
                "default": [self.budget] * k, "hard": [0] * k}[scheme]
        return self.to_point(ends)

    def to_point(self, ends) -> list[int]:
        """The point of the stage ends ``ends`` (the inverse of :meth:`ends`)."""
        raise NotImplementedError

    def curriculum(self, point) -> Curriculum:
        """The curriculum ``point`` stands for; a stage given no episodes is dropped."""
        ends = self.ends(point)
        bounds = [0, *ends, self.budget]
        kept = [(bounds[i], self.setting.stages[i]) for i in range(len(self.setting.stages))
                if bounds[i + 1] > bounds[i]]
        return Curriculum.from_changepoints([b for b, _ in kept[1:]], [p for _, p in kept],
                                            self.budget)

    def shares(self, point) -> list[float]:
        """Each stage's share of the budget under ``point`` (empty stages 0)."""
        bounds = [0, *self.ends(point), self.budget]
        return [(bounds[i + 1] - bounds[i]) / self.budget
                for i in range(len(self.setting.stages))]


@dataclass(frozen=True)
class ChangepointSpace(SearchSpace):
    """The paper's space: the changepoints themselves, in the setting's box (scaled to the
    budget), every stage always trained."""

    name: ClassVar[str] = "changepoints"
    incumbents: ClassVar[tuple[str, ...]] = ("manual",)
    point_label: ClassVar[str] = "Changepoints"

    def bounds(self) -> list[tuple[int, int]]:
        return self.setting.scaled_bounds(self.budget)

    def length_scales(self) -> list[float]:
        return self.setting.scaled_length_scales(self.budget)

    def warmup(self, n: int) -> list[list[int]]:
        """The authors' warm-up points (scaled to the budget) where the setting has them and
        ``n`` is their number (they include the manual curriculum), else ``n`` points evenly
        spaced along the diagonal of the box."""
        # the box's geometry only: the optimiser's package, imported when a design is asked
        from bocurriculum.search.space import is_feasible, validate_bounds, warmup_points

        bounds = self.bounds()
        warm = self.setting.warmup
        if warm and n == len(warm):
            f = self.budget / PAPER_EPISODES
            points = [[round(v * f) for v in p] for p in warm]
            box = validate_bounds(bounds)
            if len({tuple(p) for p in points}) == n and all(is_feasible(p, box)
                                                            for p in points):
                return points
        return warmup_points(bounds, n)

    def ends(self, point) -> list[int]:
        return [int(c) for c in point]

    def to_point(self, ends) -> list[int]:
        return [int(c) for c in ends]

    def curriculum(self, point) -> Curriculum:
        # every stage is trained: a point out of order is refused by the curriculum itself
        return self.setting.curriculum(point, budget=self.budget)


@dataclass(frozen=True)
class FractionsSpace(SearchSpace):
    """Every schedule of the stages in order: stage ``i`` gets a share of the budget, any share
    may be 0 (the first stage's included), so the space holds PPO-Default (all on the first
    stage), hard-only (all on the last), the manual curriculum and the paper's box.

    Its points are the cumulative ends ``c_1 <= ... <= c_k`` (episodes, ``0..budget``) stored
    for the optimiser, which searches strictly increasing integer vectors, as
    ``u_i = c_i + (i - 1)``: ``u`` is strictly increasing exactly when ``c`` is
    non-decreasing. A share of 0 drops its stage.
    """

    name: ClassVar[str] = "fractions"
    incumbents: ClassVar[tuple[str, ...]] = ("manual", "default", "hard")
    point_label: ClassVar[str] = "Point u (fractions space; changepoint i = u_i − i)"
    description: ClassVar[str] = " (fractions space: every schedule of the stages)"

    def bounds(self) -> list[tuple[int, int]]:
        return [(i, self.budget + i) for i in range(self.dim)]

    def length_scales(self) -> list[float]:
        return [FRACTIONS_LENGTH_SCALE * self.budget] * self.dim

    def ends(self, point) -> list[int]:
        ends = [int(u) - i for i, u in enumerate(point)]
        if (len(ends) != self.dim or any(not 0 <= c <= self.budget for c in ends)
                or ends != sorted(ends)):
            raise ConfigError(
                f"a fractions point of setting {self.setting.name!r} is {self.dim} strictly "
                f"increasing integers u_i = c_i + i (c non-decreasing in [0, {self.budget}]); "
                f"got {list(point)}")
        return ends

    def to_point(self, ends) -> list[int]:
        """E.g. the manual changepoints, ``[budget] * k`` for PPO-Default, ``[0] * k`` for
        hard-only."""
        return [int(c) + i for i, c in enumerate(ends)]

    def warmup(self, n: int) -> list[list[int]]:
        """``n`` points spread over the simplex of shares: the equal shares first, then for
        each stage (the last first) the schedule that gives it 5/8 of the budget and the
        others 1/8 each, then (beyond ``1 + stages`` points) scrambled Sobol points with a
        fixed seed, each sorted into stage ends (a uniform point of the ordered region is a
        uniform schedule). The box's diagonal, the changepoint space's design, would only
        give two-stage schedules here."""
        k, budget = len(self.setting.stages), self.budget
        shares = [[1.0 / k] * k]
        for heavy in reversed(range(k)):
            shares.append([5 / 8 if i == heavy else 3 / 8 / (k - 1) for i in range(k)])
        points: list[list[int]] = []

        def add(ends: list[float]) -> None:
            p = self.to_point([min(max(round(c), 0), budget) for c in ends])
            if p not in points and p == sorted(set(p)):
                points.append(p)

        for sh in shares:
            if len(points) == n:
                return points
            add([sum(sh[: i + 1]) * budget for i in range(k - 1)])
        from scipy.stats import qmc

        sobol = qmc.Sobol(k - 1, scramble=True, seed=0)
        while len(points) < n:
            for u in sobol.random(8):
                if len(points) < n:
                    add(sorted(float(v) * budget for v in u))
        return points


#: The search spaces by their name in ``search.space``.
SPACES: dict[str, type[SearchSpace]] = {s.name: s for s in (ChangepointSpace, FractionsSpace)}


def search_space(name: str, setting: Setting, budget: int) -> SearchSpace:
    """The space ``name`` of ``setting`` for ``budget`` episodes."""
    if name not in SPACES:
        raise ConfigError(f"search.space must be one of {list(SPACES)}; got {name!r}")
    return SPACES[name](setting, budget)
