"""The search spaces of a setting: the paper's changepoint box and the fractions space."""

import pytest

from bocurriculum.config import load_config
from bocurriculum.curriculum import (
    SPACES,
    ChangepointSpace,
    Curriculum,
    FractionsSpace,
    search_space,
)
from bocurriculum.errors import ConfigError
from bocurriculum.families import get_setting
from bocurriculum.search import is_feasible, validate_bounds

BOTH = get_setting("both")
B = 400
FR = FractionsSpace(BOTH, B)
CP = ChangepointSpace(BOTH, B)


def test_fractions_points_round_trip_curricula_through_the_optimiser_s_box():
    box = validate_bounds(FR.bounds())
    manual = BOTH.manual_curriculum(B)
    for ends, expected in (
            (manual.changepoints, manual),
            ([B, B, B], Curriculum.constant(BOTH.stages[0], B)),  # PPO-Default
            ([0, 0, 0], Curriculum.constant(BOTH.stages[-1], B)),  # hard-only
            ([0, 100, 100], Curriculum.from_changepoints(
                [100], [BOTH.stages[1], BOTH.stages[3]], B))):  # empty stages dropped
        u = FR.to_point(ends)
        assert is_feasible(u, box), (ends, u)
        got = FR.curriculum(u)
        assert got == expected, ends
        assert sum(FR.shares(u)) == pytest.approx(1.0)
    # the paper's whole box lies inside the fractions space
    corners = [[lo for lo, _ in BOTH.scaled_bounds(B)], [hi for _, hi in BOTH.scaled_bounds(B)]]
    for c in corners:
        assert is_feasible(FR.to_point(c), box)
        assert (FR.curriculum(FR.to_point(c))
                == CP.curriculum(c))


def test_the_changepoints_space_is_the_paper_s_box_and_bad_points_are_refused():
    assert CP.bounds() == BOTH.scaled_bounds(B)
    assert CP.length_scales() == BOTH.scaled_length_scales(B)
    assert FR.length_scales() == [80.0] * 3
    assert search_space("fractions", BOTH, B) == FR
    with pytest.raises(ConfigError, match="search.space must be one of"):
        search_space("simplex", BOTH, B)
    with pytest.raises(ConfigError, match="a fractions point of setting 'both'"):
        FR.curriculum([10, 5, 20])  # c decreases
    with pytest.raises(ConfigError, match="a fractions point"):
        FR.curriculum([0, 1, B + 5])  # past the budget


def test_the_fractions_warmup_spreads_over_the_simplex_not_along_a_diagonal():
    box = validate_bounds(FR.bounds())
    warm = FR.warmup(5)
    assert len({tuple(p) for p in warm}) == 5 and all(is_feasible(p, box) for p in warm)
    shares = [FR.shares(p) for p in warm]
    assert shares[0] == [0.25] * 4  # the equal shares first
    # each stage is the heavy one (5/8 of the budget) of one point: all four stages appear,
    # where the box's diagonal would give only first-and-last-stage schedules
    assert sorted(max(range(4), key=s.__getitem__) for s in shares[1:]) == [0, 1, 2, 3]
    more = FR.warmup(9)
    assert more[:5] == warm and len({tuple(p) for p in more}) == 9
    assert all(is_feasible(p, box) for p in more)
    assert FR.warmup(9) == more  # a fixed design


def test_each_space_holds_its_incumbents_and_a_study_chooses_its_space_once():
    manual = list(BOTH.manual_curriculum(B).changepoints)
    assert CP.point_of("manual") == manual
    assert CP.curriculum(CP.point_of("manual")) == BOTH.manual_curriculum(B)
    assert FR.curriculum(FR.point_of("default")) == Curriculum.constant(BOTH.stages[0], B)
    assert FR.curriculum(FR.point_of("hard")) == Curriculum.constant(BOTH.stages[-1], B)
    with pytest.raises(ConfigError, match="'hard' is not a point of the changepoints space"):
        CP.point_of("hard")
    assert [SPACES[n].incumbents for n in ("changepoints", "fractions")] == [
        ("manual",), ("manual", "default", "hard")]
    cfg = load_config("smoke", overrides={"search": {"space": "fractions"}})
    assert cfg.search_space == FractionsSpace(cfg.setting_obj, cfg.train.episodes)
    with pytest.raises(ConfigError, match="search.incumbent 'hard' is not a point of the "
                                          "changepoints space.*search.space = 'fractions'"):
        load_config("smoke", overrides={"search": {"race_seeds": 4, "confirm_seeds": 2,
                                                   "incumbent": "hard"}})
