"""Property tests of the track generator over the whole turn-rate range and random seeds."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bocurriculum.envs.params import PARAM_RANGES
from bocurriculum.envs.track import (
    BORDER_MIN_COUNT,
    CHECKPOINTS,
    MAX_ATTEMPTS,
    PLAYFIELD,
    TRACK_DETAIL_STEP,
    TRACK_WIDTH,
    generate_track,
)

KAPPA = st.floats(*PARAM_RANGES["turn_rate"], allow_nan=False)
SEED = st.integers(0, 2**64 - 1)


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def _runs(flags: np.ndarray) -> list[int]:
    """Lengths of the cyclic runs of True in ``flags``."""
    if flags.all():
        return [len(flags)]
    start = int(np.argmin(flags))  # a False: no run wraps past it
    rolled = np.roll(flags, -start)
    runs, n = [], 0
    for f in rolled:
        if f:
            n += 1
        elif n:
            runs.append(n)
            n = 0
    return runs + ([n] if n else [])


@settings(max_examples=100, deadline=None)
@given(kappa=KAPPA, seed=SEED)
def test_a_track_is_a_closed_loop_of_fixed_steps(kappa, seed):
    track = generate_track(np.random.default_rng(seed), kappa)
    p, n = track.points, len(track)
    assert track.turn_rate == kappa and 1 <= track.attempts <= MAX_ATTEMPTS
    assert p.shape == (n, 4) and p.dtype == np.float64 and np.isfinite(p).all()
    assert track.border.shape == (n,) and track.border.dtype == bool
    assert n >= BORDER_MIN_COUNT + 2
    # The centre line lies well inside the playfield: the car starts on it.
    assert np.abs(p[:, 2:4]).max() < PLAYFIELD
    # Consecutive points are one detail step apart ...
    step = np.hypot(*np.diff(p[:, 2:4], axis=0).T)
    np.testing.assert_allclose(step, TRACK_DETAIL_STEP, rtol=1e-9)
    # ... and the loop is glued as CarRacing glues it (its own, heading-weighted, distance).
    b0 = p[0, 1]
    dx, dy = p[0, 2:4] - p[-1, 2:4]
    assert math.hypot(math.cos(b0) * dx, math.sin(b0) * dy) <= TRACK_DETAIL_STEP
    # It goes round the origin once: the polar angle of the points winds by one full turn.
    winding = _wrap(np.diff(np.arctan2(p[:, 3], p[:, 2]), append=np.arctan2(p[0, 3], p[0, 2])))
    assert abs(winding.sum() - 2 * np.pi) < 1e-6
    # beta is the mean of the headings before and after each step: it moves by at most kappa
    # per point, and the step is taken within kappa / 2 of the direction (-sin beta, cos beta).
    assert np.abs(_wrap(np.diff(p[:, 1]))).max() <= kappa + 1e-9
    travel = np.arctan2(*np.diff(p[:, 2:4], axis=0)[:, ::-1].T)
    along = np.arctan2(np.cos(p[1:, 1]), -np.sin(p[1:, 1]))
    assert np.abs(_wrap(travel - along)).max() <= kappa / 2 + 1e-9
    for i in (0, 1, n // 2, n - 1):
        quad = np.array(track.tile_vertices(i))
        assert np.isfinite(quad).all()
        # Each end of a tile is the road width across.
        assert math.dist(quad[0], quad[1]) == pytest.approx(2 * TRACK_WIDTH, rel=1e-9)
        assert math.dist(quad[2], quad[3]) == pytest.approx(2 * TRACK_WIDTH, rel=1e-9)


@settings(max_examples=100, deadline=None)
@given(kappa=KAPPA, seed=SEED)
def test_kerbs_mark_exactly_the_sharp_turns_spread_backwards(kappa, seed):
    """A kerb starts where BORDER_MIN_COUNT successive heading steps all exceed 0.2 kappa in
    the same direction, and covers those tiles; every kerb run is at least that long."""
    track = generate_track(np.random.default_rng(seed), kappa)
    beta, border, n = track.points[:, 1], track.border, len(track)
    d = beta - np.roll(beta, 1)  # d[i] = beta[i] - beta[i - 1], tile 0 across the seam
    sharp = [
        i for i in range(n)
        if all(abs(d[i - k]) > 0.2 * kappa for k in range(BORDER_MIN_COUNT))
        and abs(sum(np.sign(d[i - k]) for k in range(BORDER_MIN_COUNT))) == BORDER_MIN_COUNT
    ]
    for i in sharp:
        assert all(border[i - k] for k in range(BORDER_MIN_COUNT)), i
    assert border.any() == bool(sharp)
    assert all(r >= BORDER_MIN_COUNT for r in _runs(border))
    # Kerbs spread backwards from sharp tiles only: a kerb tile has a sharp tile at most
    # BORDER_MIN_COUNT - 1 tiles ahead, or lies in the run across the seam (where Gymnasium's
    # in-place spreading wraps round and spreads again).
    ahead = np.zeros(n, dtype=bool)
    for i in sharp:
        for k in range(BORDER_MIN_COUNT):
            ahead[i - k] = True
    seam_run = np.zeros(n, dtype=bool)  # the kerb run that crosses the seam, if any
    if border[0] and border[-1]:
        for order in (range(n), range(n - 1, -1, -1)):
            for j in order:
                if not border[j]:
                    break
                seam_run[j] = True
    assert np.all(~border | ahead | seam_run)


@settings(max_examples=50, deadline=None)
@given(kappa=KAPPA, seed=SEED)
def test_each_attempt_draws_two_numbers_per_checkpoint_and_nothing_else(kappa, seed):
    """``generate_track`` is pure given its generator and leaves it exactly 2 x CHECKPOINTS
    draws per attempt further on (CarRacing's consumption)."""
    rng = np.random.default_rng(seed)
    track = generate_track(rng, kappa)
    again = generate_track(np.random.default_rng(seed), kappa)
    assert np.array_equal(track.points, again.points)
    assert np.array_equal(track.border, again.border) and track.attempts == again.attempts
    ref = np.random.default_rng(seed)
    ref.random(2 * CHECKPOINTS * track.attempts)
    assert rng.bit_generator.state == ref.bit_generator.state
