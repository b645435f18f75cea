import itertools

import gymnasium as gym
import numpy as np
import pytest

import bocurriculum  # noqa: F401
from bocurriculum.envs import ENV_ID, CarRacingObstacles
from bocurriculum.envs.obstacles import MIN_GAP
from bocurriculum.envs.scripted import TrackFollower
from bocurriculum.envs.sensors import FIELD_NAMES


def make(**kw):
    kw.setdefault("obs_type", "state")
    return gym.make(ENV_ID, **kw)


def run(env, driver, n=None):
    rows = []
    while True:
        obs, r, term, trunc, info = env.step(driver())
        rows.append((obs, r, term, trunc, info))
        if term or trunc or (n and len(rows) >= n):
            return rows


# seed 0 in the fast tier; seed 7, a second whole episode beside Gymnasium's, in the full suite
@pytest.mark.parametrize("seed", [0, pytest.param(7, marks=pytest.mark.slow)])
def test_reproduces_carracing_v3_without_obstacles(seed):
    ref = gym.make("CarRacing-v3")
    env = make(obstacle_prob=0.0)
    ref.reset(seed=seed)
    env.reset(seed=seed)
    driver = TrackFollower(env, speed=40.0)  # the tracks are identical, so is the driver
    for step in range(400):
        a = driver()
        _, r1, t1, tr1, _ = ref.step(a)
        _, r2, t2, tr2, info = env.step(a)
        assert (r1, t1, tr1) == (r2, t2, tr2), step
        assert tuple(ref.unwrapped.car.hull.position) == tuple(env.unwrapped.car.hull.position)
        if t1 or tr1:
            break
    assert info["tiles_visited"] > 80  # the check covered real driving, not the grass


def test_obstacle_rules_over_many_seeds():
    env = make(obstacle_prob=0.13).unwrapped
    sides = set()
    total = 0
    for seed in range(40):
        env.reset(seed=seed)
        tiles = [o.tile for o in env.obstacles]
        total += len(tiles)
        assert all(t > MIN_GAP for t in tiles)
        assert all(b - a > MIN_GAP for a, b in itertools.pairwise(tiles))
        assert not any(env.track.border[t] for t in tiles)
        sides |= {o.side for o in env.obstacles}
    assert sides == {-1, 1}
    assert total > 40


def test_obstacle_prob_never_changes_the_track_and_zero_means_none():
    env = make().unwrapped
    tracks = []
    for p in (0.0, 0.05, 0.5):
        env.reset(seed=11, options={"obstacle_prob": p})
        tracks.append(env.track.points.copy())
        assert (len(env.obstacles) == 0) == (p == 0.0)
    assert all(np.array_equal(tracks[0], t) for t in tracks[1:])


def _drive_into_first_obstacle(solid=False, speeds=False):
    env = make(obstacle_prob=0.2, solid_obstacles=solid)
    env.reset(seed=2)
    u = env.unwrapped
    first = u.obstacles[0]
    # Keep the car's centre in the middle of the obstacle's half of the road.
    driver = TrackFollower(env, speed=20.0, lateral=first.side * 3.3)
    rows, speed = [], []
    while True:
        _obs, r, term, trunc, info = env.step(driver())
        rows.append((r, info))
        speed.append(float(np.hypot(*u.car.hull.linearVelocity)))
        idx = u._sensors.idx
        if idx > first.tile + 3 or term or trunc:
            return (u, rows, speed) if speeds else (u, rows)


def test_driving_into_an_obstacle_is_exactly_one_collision_and_minus_50():
    u, rows = _drive_into_first_obstacle()
    assert rows[-1][1]["collisions"] == 1
    hit = next(k for k, (_, info) in enumerate(rows) if info["collisions"] == 1)
    prev_tiles = rows[hit - 1][1]["tiles_visited"]
    tiles_gain = (rows[hit][1]["tiles_visited"] - prev_tiles) * 1000.0 / u.track.points.shape[0]
    assert rows[hit][0] == pytest.approx(-0.1 + tiles_gain - 50.0)


def test_solid_obstacle_is_bumped_into():
    _u, rows, speeds = _drive_into_first_obstacle(solid=True, speeds=True)
    assert rows[-1][1]["collisions"] == 1
    hit = next(k for k, (_, info) in enumerate(rows) if info["collisions"] == 1)
    # The body stops the car (a pass-through obstacle, below, leaves its speed as it was).
    assert max(speeds[hit + 1:hit + 4]) < 0.5 * speeds[hit - 1]
    _u, rows, free = _drive_into_first_obstacle(solid=False, speeds=True)
    hit = next(k for k, (_, info) in enumerate(rows) if info["collisions"] == 1)
    assert min(free[hit + 1:hit + 4]) > 0.9 * free[hit - 1]


def test_episode_return_is_the_sum_of_its_parts():
    env = make(obstacle_prob=0.1)
    env.reset(seed=4)
    rows = run(env, TrackFollower(env, speed=45.0))
    info = rows[-1][-1]
    ret = sum(r for _, r, *_ in rows)
    assert not info["out_of_playfield"]
    expected = (
        -0.1 * info["steps"]
        + 1000.0 / info["tiles_total"] * info["tiles_visited"]
        - 50.0 * info["collisions"]
    )
    assert ret == pytest.approx(expected, abs=1e-6)
    assert info["tiles_visited"] > 200


def test_leaving_the_playfield_gives_minus_100_and_ends():
    env = make(obstacle_prob=0.0)
    env.reset(seed=0)
    env.unwrapped.car.hull.position = (400.0, 0.0)
    _, r, term, _, info = env.step(np.array([0.0, 0.0, 0.0]))
    assert term and r == -100.0 and info["out_of_playfield"]


def test_frame_skip_repeats_physics_and_limits_time_in_physics_steps():
    env = make(frame_skip=4, obstacle_prob=0.0)
    env.reset(seed=1)
    n = 0
    while True:
        _, _, term, trunc, info = env.step(np.array([0.0, 0.0, 0.0], dtype=np.float32))
        n += 1
        assert info["steps"] == 4 * n
        if term or trunc:
            break
    assert trunc and info["steps"] == 1000 and n == 250


def test_same_seed_and_actions_give_identical_episodes():
    outs = []
    for _ in range(2):
        env = make(obstacle_prob=0.1)
        env.reset(seed=5)
        outs.append(run(env, TrackFollower(env), n=200))
    for (o1, r1, *_ , i1), (o2, r2, *_, i2) in zip(*outs):
        assert np.array_equal(o1, o2) and r1 == r2 and i1 == i2


def test_reset_options_change_parameters_from_then_on():
    env = make()
    _, info = env.reset(seed=0, options={"turn_rate": 0.61, "obstacle_prob": 0.11})
    assert (info["turn_rate"], info["obstacle_prob"]) == (0.61, 0.11)
    _, info = env.reset()
    assert (info["turn_rate"], info["obstacle_prob"]) == (0.61, 0.11)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"turn_rate": 5.0}, r"turn_rate must be in \[0.05, 1.0\]; got 5.0"),
        ({"turn_rate": "fast"}, "turn_rate must be a number"),
        ({"obstacle_prob": -0.1}, r"obstacle_prob must be in \[0.0, 1.0\]"),
        ({"obs_type": "lidar"}, "obs_type"),
        ({"frame_skip": 0}, "frame_skip"),
        ({"render_mode": "video"}, "render_mode"),
    ],
)
def test_bad_parameters_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        CarRacingObstacles(**kwargs)


def test_bad_reset_options_raise():
    env = make()
    with pytest.raises(ValueError, match="obstacle_prob"):
        env.reset(seed=0, options={"obstacle_prob": 2})
    with pytest.raises(ValueError, match="reset options"):
        env.reset(seed=0, options={"friction": 2})


def test_state_observation_is_bounded_and_informative():
    env = make(obstacle_prob=0.13)
    _obs, _ = env.reset(seed=3)
    rows = run(env, TrackFollower(env), n=300)
    X = np.array([o for o, *_ in rows])
    assert X.dtype == np.float32 and X.shape[1] == env.observation_space.shape[0]
    assert np.all(np.abs(X) <= 1.0)
    assert (X.std(axis=0) > 0).sum() >= X.shape[1] - 6  # most fields move
    centre_ray = FIELD_NAMES.index("obstacle_ray_+0")
    assert X[:, centre_ray].min() < 0.9  # an obstacle ahead is seen


@pytest.mark.parametrize("obs_type", ["state", "pixels"])
def test_gymnasium_env_checker_and_sb3_check_env_pass(obs_type, recwarn):
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    gym_check(CarRacingObstacles(obs_type=obs_type), skip_render_check=True)
    sb3_check(CarRacingObstacles(obs_type=obs_type), warn=True)
    ours = [w for w in recwarn if "bocurriculum" in str(w.filename)]
    assert not ours, [str(w.message) for w in ours]


def test_pixel_observation_and_video_frame():
    env = make(obs_type="pixels", render_mode="rgb_array", obstacle_prob=0.13)
    obs, _ = env.reset(seed=3)
    assert obs.shape == (96, 96, 3) and obs.dtype == np.uint8
    frame = env.render()
    assert frame.shape == (400, 600, 3)
    # The indicator bar (black) fills the bottom rows; the road, grass and car the rest.
    assert obs[-3:].mean() < 60 and obs[:80].std() > 10


def test_frame_skip_is_a_true_action_repeat():
    """k physics steps of one agent step equal k single steps with the same action."""
    a = make(frame_skip=4, obstacle_prob=0.1)
    b = make(frame_skip=1, obstacle_prob=0.1)
    a.reset(seed=3)
    b.reset(seed=3)
    driver = TrackFollower(a)
    for _ in range(60):
        action = driver()
        _, ra, *_ = a.step(action)
        rb = sum(b.step(action)[1] for _ in range(4))
        assert tuple(a.unwrapped.car.hull.position) == tuple(b.unwrapped.car.hull.position)
        assert ra == pytest.approx(rb)
