import numpy as np
import pytest

from bocurriculum.search.space import (
    is_feasible,
    random_points,
    to_feasible,
    validate_bounds,
    validate_point,
    warmup_points,
)

BOTH = [[150, 250], [330, 450], [730, 830]]
AUTHORS_WARMUP = [[158, 334, 735], [178, 365, 748], [198, 396, 775], [218, 427, 795],
                  [238, 442, 820]]


@pytest.mark.parametrize(
    ("bounds", "match"),
    [
        ([150, 250], r"shape \(d, 2\)"),
        ([[150, 250, 300]], r"shape \(d, 2\)"),
        ([[250, 150]], r"bounds\[0\] must have lower < upper; got \(250, 150\)"),
        ([[1, 1]], "lower < upper"),
        ([[0, np.inf]], "finite"),
        ([[0.5, 10]], "integers"),
        ([[0, 10], [0, 5], [0, 1]], "strictly increasing integer point; dimension 2"),
        ("abc", "sequence of"),
    ],
)
def test_validate_bounds_rejects(bounds, match):
    with pytest.raises(ValueError, match=match):
        validate_bounds(bounds)


def test_validate_point_names_coordinate():
    box = validate_bounds(BOTH)
    with pytest.raises(ValueError, match=r"coordinate 1 is 500, outside \[330, 450\]"):
        validate_point([200, 500, 800], box)
    with pytest.raises(ValueError, match="3 coordinates"):
        validate_point([200, 400], box)


def test_to_feasible_always_valid_even_for_overlapping_ranges():
    rng = np.random.default_rng(0)
    for bounds in (BOTH, [[0, 10], [0, 10], [0, 10]], [[5, 9], [0, 10], [2, 11]]):
        box = validate_bounds(bounds)
        x = rng.uniform(box[:, 0] - 20, box[:, 1] + 20, size=(2000, len(box)))
        for p in to_feasible(x, box):
            assert is_feasible(p, box), (bounds, p)


def test_to_feasible_keeps_valid_points_and_rounds():
    box = validate_bounds(BOTH)
    assert to_feasible(np.array([198.4, 396.6, 775.0]), box).tolist() == [198, 397, 775]
    assert to_feasible(np.array([100.0, 500.0, 900.0]), box).tolist() == [150, 450, 830]


def test_warmup_is_even_along_the_diagonal_like_the_authors():
    pts = warmup_points(BOTH, 5)
    assert pts == [[160, 342, 740], [180, 366, 760], [200, 390, 780], [220, 414, 800],
                   [240, 438, 820]]
    # the authors' hand-placed design, to within a dozen episodes per changepoint
    assert np.max(np.abs(np.array(pts) - AUTHORS_WARMUP)) <= 24
    steps = np.diff(np.array(pts), axis=0)
    assert np.all(steps > 0) and np.ptp(steps, axis=0).max() <= 1


def test_warmup_points_are_valid_and_distinct():
    box = validate_bounds([[0, 12], [3, 14], [5, 20]])
    pts = warmup_points(box.tolist(), 6)
    assert len({tuple(p) for p in pts}) == 6
    assert all(is_feasible(p, box) for p in pts)
    assert warmup_points(BOTH, 1) == [[200, 390, 780]]


def test_warmup_rejects_bad_n():
    with pytest.raises(ValueError, match="must be an integer >= 1; got 0"):
        warmup_points(BOTH, 0)
    with pytest.raises(ValueError, match="not distinct"):
        warmup_points([[0, 2], [1, 3]], 5)


BOX = [[60, 100], [132, 180], [292, 332]]  # the quick preset's bounds


def test_random_points_are_feasible_distinct_new_and_deterministic_for_a_seed():
    warm = warmup_points(BOX, 5)
    pts = random_points(BOX, 40, seed=3, exclude=warm)
    box = validate_bounds(BOX)
    assert len(pts) == 40 and all(is_feasible(p, box) for p in pts)
    assert all(all(isinstance(v, int) for v in p) for p in pts)
    assert len({tuple(p) for p in pts}) == 40
    assert not {tuple(p) for p in pts} & {tuple(p) for p in warm}
    assert random_points(BOX, 40, seed=3, exclude=warm) == pts
    assert random_points(BOX, 40, seed=4, exclude=warm) != pts


def test_random_points_cover_the_box_uniformly():
    """Rejection sampling keeps every feasible point equally likely: each coordinate's mean
    sits near its range's middle (these ranges do not overlap, so none is rejected)."""
    pts = np.array(random_points(BOX, 3000, seed=0))
    mid = np.array(BOX, dtype=float).mean(axis=1)
    half = np.diff(np.array(BOX, dtype=float), axis=1)[:, 0] / 2
    assert np.all(np.abs(pts.mean(axis=0) - mid) < 0.05 * half)
    assert np.all(pts.min(axis=0) == np.array(BOX)[:, 0])
    assert np.all(pts.max(axis=0) == np.array(BOX)[:, 1])


def test_random_points_in_overlapping_ranges_stay_increasing():
    pts = random_points([[0, 5], [0, 5], [0, 5]], 20, seed=1)  # 20 = C(6, 3): all of them
    assert sorted(map(tuple, pts)) == sorted(
        (a, b, c) for a in range(6) for b in range(6) for c in range(6) if a < b < c)
    with pytest.raises(ValueError, match="found only 20 of 21 distinct feasible points"):
        random_points([[0, 5], [0, 5], [0, 5]], 21, seed=1, max_draws=20_000)
