"""The search spaces of a setting: the paper's changepoint box and the fractions space."""

import pytest

from bocurriculum.curriculum import Curriculum
from bocurriculum.errors import ConfigError
from bocurriculum.families import get_setting
from bocurriculum.search import is_feasible, validate_bounds

BOTH = get_setting("both")
B = 400


def test_fractions_points_round_trip_curricula_through_the_optimiser_s_box():
    box = validate_bounds(BOTH.space_bounds("fractions", B))
    manual = BOTH.manual_curriculum(B)
    for ends, expected in (
            (manual.changepoints, manual),
            ([B, B, B], Curriculum.constant(BOTH.stages[0], B)),  # PPO-Default
            ([0, 0, 0], Curriculum.constant(BOTH.stages[-1], B)),  # hard-only
            ([0, 100, 100], Curriculum.from_changepoints(
                [100], [BOTH.stages[1], BOTH.stages[3]], B))):  # empty stages dropped
        u = BOTH.to_fractions(ends)
        assert is_feasible(u, box), (ends, u)
        got = BOTH.space_curriculum("fractions", u, B)
        assert got == expected, ends
        assert sum(BOTH.shares("fractions", u, B)) == pytest.approx(1.0)
    # the paper's whole box lies inside the fractions space
    corners = [[lo for lo, _ in BOTH.scaled_bounds(B)], [hi for _, hi in BOTH.scaled_bounds(B)]]
    for c in corners:
        assert is_feasible(BOTH.to_fractions(c), box)
        assert (BOTH.space_curriculum("fractions", BOTH.to_fractions(c), B)
                == BOTH.space_curriculum("changepoints", c, B))


def test_the_changepoints_space_is_the_paper_s_box_and_bad_points_are_refused():
    assert BOTH.space_bounds("changepoints", B) == BOTH.scaled_bounds(B)
    assert BOTH.space_length_scales("changepoints", B) == BOTH.scaled_length_scales(B)
    assert BOTH.space_length_scales("fractions", B) == [80.0] * 3
    with pytest.raises(ConfigError, match="search.space must be one of"):
        BOTH.space_bounds("simplex", B)
    with pytest.raises(ConfigError, match="a fractions point of setting 'both'"):
        BOTH.space_curriculum("fractions", [10, 5, 20], B)  # c decreases
    with pytest.raises(ConfigError, match="a fractions point"):
        BOTH.space_curriculum("fractions", [0, 1, B + 5], B)  # past the budget


def test_the_fractions_warmup_spreads_over_the_simplex_not_along_a_diagonal():
    box = validate_bounds(BOTH.space_bounds("fractions", B))
    warm = BOTH.fractions_warmup(5, B)
    assert len({tuple(p) for p in warm}) == 5 and all(is_feasible(p, box) for p in warm)
    shares = [BOTH.shares("fractions", p, B) for p in warm]
    assert shares[0] == [0.25] * 4  # the equal shares first
    # each stage is the heavy one (5/8 of the budget) of one point: all four stages appear,
    # where the box's diagonal would give only first-and-last-stage schedules
    assert sorted(max(range(4), key=s.__getitem__) for s in shares[1:]) == [0, 1, 2, 3]
    more = BOTH.fractions_warmup(9, B)
    assert more[:5] == warm and len({tuple(p) for p in more}) == 9
    assert all(is_feasible(p, box) for p in more)
    assert BOTH.fractions_warmup(9, B) == more  # a fixed design
