import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils import seeding

from bocurriculum.envs.track import generate_track


@pytest.mark.parametrize("seed", range(8))
def test_same_track_and_random_stream_as_carracing_v3(seed):
    ref = gym.make("CarRacing-v3").unwrapped
    ref.reset(seed=seed)
    rng, _ = seeding.np_random(seed)
    track = generate_track(rng, 0.31)
    assert np.array_equal(np.array(ref.track), track.points)
    quads = []
    road = track.road_quads()  # what a reset builds: the same floats as tile_vertices
    for i in range(len(track)):
        assert road[i] == track.tile_vertices(i)
        quads.append(road[i])
        if track.border[i]:
            quads.append(track.kerb_vertices(i))
    assert len(quads) == len(ref.road_poly)
    for mine, (theirs, _) in zip(quads, ref.road_poly):
        assert np.array_equal(np.array(mine), np.array(theirs))
    # The generator is left exactly where CarRacing leaves its np_random.
    assert rng.bit_generator.state == ref.np_random.bit_generator.state
    ref.close()


def test_deterministic_and_pure():
    a = generate_track(np.random.default_rng(3), 0.5)
    b = generate_track(np.random.default_rng(3), 0.5)
    assert np.array_equal(a.points, b.points) and np.array_equal(a.border, b.border)


def _max_heading_step(track):
    d = np.diff(track.points[:, 1])
    return np.abs((d + np.pi) % (2 * np.pi) - np.pi).max()


def test_turn_rate_caps_heading_change_and_sharpens_tracks():
    easy = [generate_track(np.random.default_rng(s), 0.31) for s in range(10)]
    hard = [generate_track(np.random.default_rng(s), 0.71) for s in range(10)]
    # beta is the mean of two successive headings, each step moves by at most kappa.
    assert all(_max_heading_step(t) <= 0.31 + 1e-9 for t in easy)
    assert all(_max_heading_step(t) <= 0.71 + 1e-9 for t in hard)
    assert np.mean([_max_heading_step(t) for t in hard]) > np.mean(
        [_max_heading_step(t) for t in easy]
    )


def test_tracks_close_for_the_whole_supported_range():
    for kappa in (0.05, 0.31, 0.71, 1.0):
        track = generate_track(np.random.default_rng(0), kappa)
        gap = np.hypot(*(track.points[0, 2:4] - track.points[-1, 2:4]))
        assert gap < 21 / 6.0 * 3  # the loop is cut one point short, as in CarRacing


def test_bad_turn_rate():
    with pytest.raises(ValueError, match="turn_rate"):
        generate_track(np.random.default_rng(0), 0.0)
