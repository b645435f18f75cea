"""The BO search's warm-up design (the first points it trains, before the GP proposes)."""

from __future__ import annotations

from bocurriculum.curriculum import PAPER_EPISODES


def warmup_design(setting, budget: int, n: int, space: str = "changepoints"
                  ) -> list[list[int]]:
    """The warm-up points: in the changepoints space the authors' five (scaled to the budget)
    where the setting has them and ``n == 5`` (they include the manual curriculum), else
    ``n`` points evenly spaced along the diagonal of the bounds; in the fractions space
    points spread over the simplex of shares (``Setting.fractions_warmup``)."""
    from bocurriculum.search.space import is_feasible, validate_bounds, warmup_points

    if space == "fractions":
        return setting.fractions_warmup(n, budget)

    bounds = setting.space_bounds(space, budget)
    if space == "changepoints" and setting.warmup and n == len(setting.warmup):
        f = budget / PAPER_EPISODES
        points = [[round(v * f) for v in p] for p in setting.warmup]
        box = validate_bounds(bounds)
        if len({tuple(p) for p in points}) == n and all(is_feasible(p, box) for p in points):
            return points
    return warmup_points(bounds, n)
