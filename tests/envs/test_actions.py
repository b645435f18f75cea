"""Action validation: invalid actions raise a ValueError that shows them, finite ones are
clipped to the action box, and valid actions act exactly as before (and as in CarRacing-v3)."""

from fractions import Fraction

import gymnasium as gym
import numpy as np
import pytest

from bocurriculum.envs.car_racing import CarRacingObstacles
from bocurriculum.envs.scripted import TrackFollower

EXPECTED = r"action must be 3 finite real numbers, shape \(3,\): steer in \[-1, 1\], gas in " \
    r"\[0, 1\], brake in \[0, 1\]"


@pytest.fixture(scope="module")
def env():
    env = CarRacingObstacles(obs_type="state", obstacle_prob=0.1)
    env.reset(seed=0)
    return env


@pytest.mark.parametrize(
    "action, shown",
    [
        ([np.nan, 0.0, 0.0], r"got \[nan,  0\.,  0\.\] \(list: not finite"),
        (np.array([0.0, np.inf, 0.0], np.float32), r"\[ 0\., inf,  0\.\] \(ndarray: not finite"),
        ((0.0, 0.0, -np.inf), r"\[ +0\., +0\., -inf\] \(tuple: not finite"),
        ([0.5, 1.0], r"got \[0\.5, 1\. \] \(list: shape \(2,\)\)"),
        (np.zeros(4), r"\(ndarray: shape \(4,\)\)"),
        (np.zeros((1, 3)), r"got \[\[0\., 0\., 0\.\]\] \(ndarray: shape \(1, 3\)\)"),
        (np.zeros(0), r"got \[\] \(ndarray: shape \(0,\)\)"),
        (0.5, r"got 0\.5 \(float: shape \(\)\)"),
        (None, r"got None \(NoneType: shape \(\)\)"),
        ([[0.0, 1.0], 0.5, 0.0], r"got \[\[0\.0, 1\.0\], 0\.5, 0\.0\] \(list: not an array"),
        ("gas", r"got 'gas' \(str: shape \(\)\)"),
        (["1", "0", "0"], r"\(list: dtype <U1, not real numbers\)"),
        ([1 + 2j, 0, 0], r"\(list: dtype complex128, not real numbers\)"),
        ([None, 1, 0], r"got \[None, 1, 0\] \(list: dtype object, not real numbers\)"),
        ([10**400, 0, 0], r"\(list: not finite as float64\)"),
        (np.zeros(10_000), r"got \[0\., 0\., 0\., \.\.\., 0\., 0\., 0\.\] \(ndarray: shape"),
    ],
)
def test_invalid_actions_raise_naming_the_action_and_the_rule(env, action, shown):
    steps = env.steps
    with pytest.raises(ValueError, match=EXPECTED) as err:
        env.step(action)
    assert err.match(shown)
    assert env.steps == steps  # nothing moved


def test_errors_are_value_errors_also_through_gymnasium_make():
    env = gym.make("bocurriculum/CarRacingObstacles-v0", obs_type="state")
    env.reset(seed=1)
    with pytest.raises(ValueError, match=r"got \[nan, nan, nan\]"):
        env.step(np.full(3, np.nan, np.float32))
    env.step(np.zeros(3, np.float32))  # the env is still usable


EXTREME = [
    [1e30, -1e30, 1e30],
    [-1e30, 1e30, -1e30],
    [np.finfo(np.float64).max, np.finfo(np.float64).max, -np.finfo(np.float64).max],
    [-5.0, 2.0, -0.5],
    [1.0000000000000002, -2e-16, 1.5],
    [10**30, 10**30, 0],  # Python ints beyond int64: an object array
]


def test_finite_out_of_range_actions_act_as_their_clipped_values():
    """Two envs on the same track: one gets wild actions, the other their clipped values."""
    wild = CarRacingObstacles(obs_type="state", obstacle_prob=0.1)
    tame = CarRacingObstacles(obs_type="state", obstacle_prob=0.1)
    wild.reset(seed=6)
    tame.reset(seed=6)
    driver = TrackFollower(tame, speed=35.0)
    rng = np.random.default_rng(0)
    for step in range(240):
        base = driver().astype(np.float64)
        if step % 5 == 0:
            a = list(EXTREME[step // 5 % len(EXTREME)])
        else:  # the driver's action, pushed out of range where it points
            a = list(base * 10.0 ** rng.uniform(0, 30, 3))
        clipped = np.clip(np.array(a, dtype=np.float64), [-1, 0, 0], [1, 1, 1])
        o1, r1, t1, tr1, i1 = wild.step(a)
        o2, r2, t2, tr2, i2 = tame.step(clipped.astype(np.float32))
        assert np.array_equal(o1, o2) and (r1, t1, tr1, i1) == (r2, t2, tr2, i2), step
        assert tuple(wild.car.hull.position) == tuple(tame.car.hull.position), step
        if t1 or tr1:
            break
    assert i1["tiles_visited"] > 10  # the wild actions drove, not only sat at the start


def test_clipped_actions_match_carracing_v3_given_the_clipped_values():
    ref = gym.make("CarRacing-v3")
    env = CarRacingObstacles(obs_type="state", obstacle_prob=0.0)
    ref.reset(seed=3)
    env.reset(seed=3)
    driver = TrackFollower(env, speed=40.0)
    for step in range(150):
        a = driver().astype(np.float64) * (1e6 if step % 2 else 1.0)
        _, r1, t1, tr1, _ = ref.step(np.clip(a, [-1, 0, 0], [1, 1, 1]))
        _, r2, t2, tr2, _ = env.step(a)
        assert (r1, t1, tr1) == (r2, t2, tr2), step
        assert tuple(ref.unwrapped.car.hull.position) == tuple(env.car.hull.position), step
    ref.close()


def test_every_real_encoding_of_an_action_acts_the_same():
    encodings = [
        np.array([0.25, 0.5, 0.0]),
        np.array([0.25, 0.5, 0.0], np.float32),
        [0.25, 0.5, 0],
        (0.25, 0.5, 0.0),
        [Fraction(1, 4), Fraction(1, 2), 0],
        np.array([0.25, 0.5, 0.0], dtype=object),
    ]
    results = []
    for a in encodings:
        e = CarRacingObstacles(obs_type="state", obstacle_prob=0.0)
        e.reset(seed=2)
        rows = [e.step(a) for _ in range(20)]
        results.append(([r[0] for r in rows], [r[1:] for r in rows]))
    for obs, rest in results[1:]:
        assert all(np.array_equal(a, b) for a, b in zip(obs, results[0][0]))
        assert rest == results[0][1]
    e = CarRacingObstacles(obs_type="state", obstacle_prob=0.0)
    e.reset(seed=2)
    ints = [e.step(np.array([0, 1, 0]))[1] for _ in range(5)]
    e.reset(seed=2)
    assert ints == [e.step([0.0, 1.0, 0.0])[1] for _ in range(5)]


def test_the_callers_action_is_not_modified(env):
    a = np.array([5.0, -3.0, 2.0])
    env.step(a)
    assert a.tolist() == [5.0, -3.0, 2.0]
