"""FrameRenderer against Gymnasium's own CarRacing-v3 frames, plus its basic contracts."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from bocurriculum.envs.render import (
    BG_COLOR,
    ROAD_COLOR,
    FrameRenderer,
    render_track_map,
    tile_shade,
)

pytest.importorskip("Box2D")  # stock CarRacing-v3 is the reference

# Mean absolute difference to stock (levels out of 255), measured over seeds 0-5 with the
# script below (docs/renderer-notes.md): ~0.23 overall, per channel ~(0.10, 0.49, 0.11), worst
# single frame ~1.1. The thresholds leave about 2x headroom.
MAX_MEAN = 0.45
MAX_CHANNEL = (0.25, 0.9, 0.25)
MAX_FRAME = 2.5
N_STEPS = 110  # the first 50 observations are the zoom-in of the first second


def _actions(n: int):
    for i in range(n):
        yield np.array([0.5 * np.sin(i / 15.0), 0.3 if i < 100 else 0.1, 0.0])


def _scene(env):
    road_poly = env.unwrapped.road_poly
    polys = np.array([np.asarray(p, dtype=np.float64) for p, _ in road_poly])
    colors = np.array([np.asarray(c, dtype=np.float64) for _, c in road_poly])
    return polys, colors


def _sync_colors(renderer: FrameRenderer, env) -> None:
    # stock recolours tiles in place (tile.color[:] = road_color) when a wheel touches them
    for i, (_, c) in enumerate(env.unwrapped.road_poly):
        renderer.set_color(i, c)


def _stock_run(seed: int, n: int = N_STEPS):
    """Yield (stock observation, our frame) along a scripted drive."""
    env = gym.make("CarRacing-v3")
    try:
        obs, _ = env.reset(seed=seed)
        u = env.unwrapped
        renderer = FrameRenderer(96, 96)
        renderer.set_scene(*_scene(env))
        # stock shows the return before the current step's -0.1 time penalty
        yield obs, renderer.render(u.car, u.t, score=u.reward)
        for action in _actions(n):
            obs, *_ = env.step(action)
            _sync_colors(renderer, env)
            yield obs, renderer.render(u.car, u.t, score=u.reward + 0.1)
    finally:
        env.close()


@pytest.fixture(scope="module")
def stock_env():
    env = gym.make("CarRacing-v3")
    env.reset(seed=3)
    for _ in range(60):  # straight on along the road, past the zoom-in
        env.step(np.array([0.0, 0.2, 0.0]))
    yield env
    env.close()


@pytest.mark.parametrize("seed", [0, 1])
def test_matches_stock_frames(seed):
    diffs = []
    for obs, mine in _stock_run(seed):
        assert mine.shape == obs.shape == (96, 96, 3)
        assert mine.dtype == np.uint8
        d = np.abs(mine.astype(np.int16) - obs.astype(np.int16))
        diffs.append(d.reshape(-1, 3).mean(axis=0))
    diffs = np.array(diffs)  # (frames, 3)
    per_channel = diffs.mean(axis=0)
    assert diffs.mean() < MAX_MEAN, (diffs.mean(), per_channel)
    assert np.all(per_channel < MAX_CHANNEL), per_channel
    assert diffs.mean(axis=1).max() < MAX_FRAME, diffs.mean(axis=1).max()
    # the zoom-in frames are not an afterthought either
    assert diffs[:50].mean() < 2 * MAX_MEAN


def test_deterministic(stock_env):
    u = stock_env.unwrapped
    scene = _scene(stock_env)
    a, b = FrameRenderer(96, 96), FrameRenderer(96, 96)
    a.set_scene(*scene)
    b.set_scene(*scene)
    first = a.render(u.car, u.t, score=u.reward)
    assert np.array_equal(first, a.render(u.car, u.t, score=u.reward))
    assert np.array_equal(first, b.render(u.car, u.t, score=u.reward))
    for t in (0.02, 0.5):  # zoom-in frames too
        assert np.array_equal(a.render(u.car, t), b.render(u.car, t))
    # frames are fresh arrays, not views of an internal buffer
    frame = a.render(u.car, u.t)
    frame[:] = 0
    assert np.array_equal(first, a.render(u.car, u.t, score=u.reward))


def test_set_color_changes_frame(stock_env):
    u = stock_env.unwrapped
    polys, colors = _scene(stock_env)
    r = FrameRenderer(96, 96)
    r.set_scene(polys, colors)
    before = r.render(u.car, u.t)
    # the polygon whose centre lands nearest to the middle of the picture
    M = r.view_transform(*u.car.hull.position, u.car.hull.angle, u.t)
    centres = polys.mean(axis=1) @ M[:, :2].T + M[:, 2]
    i = int(np.argmin(np.linalg.norm(centres - (47.5, 40.0), axis=1)))
    assert np.all(np.abs(centres[i] - (47.5, 40.0)) < 40)
    r.set_color(i, (255, 0, 255))
    after = r.render(u.car, u.t)
    changed = np.any(after != before, axis=2)
    assert changed.sum() > 5
    assert np.any(np.all(after[changed] == (253, 0, 253), axis=1))  # smoothscale's -2
    np.testing.assert_array_equal(r.colors[i], (255, 0, 255))
    r.set_color(i, colors[i])
    assert np.array_equal(r.render(u.car, u.t), before)


def test_overlaps_paint_in_order(stock_env):
    """Overlapping polygons of one colour must not cancel (cv2.fillPoly's even-odd rule), and
    later polygons cover earlier ones."""
    u = stock_env.unwrapped
    x, y = u.car.hull.position
    ang = u.car.hull.angle
    ahead = np.array([x, y]) + 12 * np.array([-np.sin(ang), np.cos(ang)])  # 12 m ahead

    def square(c, h):
        return [c + (-h, -h), c + (h, -h), c + (h, h), c + (-h, h)]

    polys = np.array([square(ahead, 6), square(ahead + 1, 6), square(ahead, 2)])
    colors = np.array([(200, 0, 0), (200, 0, 0), (0, 0, 200)])
    r = FrameRenderer(96, 96)
    r.set_scene(polys, colors)
    assert r.num_layers == 3
    frame = r.render(u.car, u.t, indicators=False)
    M = r.view_transform(x, y, ang, u.t)
    col, row = np.rint(M[:, :2] @ ahead + M[:, 2]).astype(int)
    assert tuple(frame[row, col]) == (0, 0, 198)  # the last square, on top
    c2, r2 = np.rint(M[:, :2] @ (ahead + 3.5) + M[:, 2]).astype(int)  # in both red squares
    assert tuple(frame[r2, c2]) == (198, 0, 0)


def test_view_layout(stock_env):
    """Car at 3/4 height, heading up; black indicator bar at the bottom 1/8."""
    u = stock_env.unwrapped
    r = FrameRenderer(96, 96)
    r.set_scene(*_scene(stock_env))
    frame = r.render(u.car, u.t)
    assert np.all(frame[84:, 30:36] == 0)  # an empty stretch of the bar
    bare = r.render(u.car, u.t, indicators=False)
    assert not np.all(bare[84:] == 0)
    # the red hull is centred on (47.5, 71.5): half-way across, 3/4 down
    f = frame[56:84, 32:64].astype(int)  # around the car (kerbs are red too)
    red = (f[..., 0] > 150) & (f[..., 1] < 80) & (f[..., 2] < 80)
    rows, cols = np.nonzero(red)
    rows, cols = rows + 56, cols + 32
    assert len(rows) >= 8
    assert abs(cols.mean() - 47.5) < 1.0 and abs(rows.mean() - 71.5) < 2.0
    assert rows.min() >= 64 and rows.max() <= 79 and cols.min() >= 44 and cols.max() <= 51
    M = r.view_transform(*u.car.hull.position, u.car.hull.angle, u.t)
    np.testing.assert_allclose(M[:, :2] @ np.array(u.car.hull.position) + M[:, 2], (47.5, 71.5))


def test_other_sizes(stock_env):
    u = stock_env.unwrapped
    scene = _scene(stock_env)
    for (w, h), ss in (((600, 400), 2), ((84, 84), 1), ((97, 61), 3), ((96, 96), 4)):
        r = FrameRenderer(w, h, supersample=ss)
        r.set_scene(*scene)
        frame = r.render(u.car, u.t, score=12.0)
        assert frame.shape == (h, w, 3) and frame.dtype == np.uint8


def test_empty_scene_and_background(stock_env):
    u = stock_env.unwrapped
    r = FrameRenderer(96, 96, bg_color=(10, 20, 30), grass_color=(10, 20, 30))
    frame = r.render(u.car, u.t, indicators=False)
    top = frame[:40].reshape(-1, 3)
    assert np.all(top == (8, 18, 28))  # one colour everywhere (minus smoothscale's 2 levels)
    with pytest.raises(ValueError):
        r.set_scene(np.zeros((2, 3, 2)), np.zeros((2, 3)))
    with pytest.raises(ValueError):
        r.set_scene(np.zeros((2, 4, 2)), np.zeros((3, 3)))


def test_track_map(stock_env):
    polys, colors = _scene(stock_env)
    img = render_track_map(polys, colors, size=(400, 300))
    assert img.shape == (300, 400, 3) and img.dtype == np.uint8
    pixels = img.reshape(-1, 3)
    assert np.any(np.all(pixels == ROAD_COLOR, axis=1))
    assert np.any(np.all(pixels == BG_COLOR, axis=1))


def test_tile_shade():
    assert tile_shade(ROAD_COLOR, 0) == (102, 102, 102)
    assert tile_shade(ROAD_COLOR, 1) == (104, 104, 104)
    assert tile_shade(ROAD_COLOR, 2) == (107, 107, 107)


def test_indicators_match_stock(stock_env):
    """The bar alone, against stock's own _render_indicators on a black 1000x800 surface."""
    pygame = pytest.importorskip("pygame")
    from gymnasium.envs.box2d.car_racing import CarRacing

    u = stock_env.unwrapped
    car = u.car
    saved = (
        tuple(car.hull.linearVelocity),
        car.hull.angularVelocity,
        [w.omega for w in car.wheels],
    )
    r = FrameRenderer(96, 96, bg_color=(0, 0, 0), grass_color=(0, 0, 0))
    cases = [  # (velocity, wheel omegas, angular velocity, max abs difference)
        ((0.0, 20.0), (30.0, 30.0, 28.0, 28.0), 0.3, 3),
        ((5.0, -40.0), (-50.0, 30.0, 0.0, 1e-5), -2.0, 10),  # reversing wheel, one "off"
        ((0.0, 250.0), (10.0, 20.0, 30.0, 40.0), 3.0, 20),  # speed bar above the black bar
    ]
    try:
        for velocity, omegas, angular, tol in cases:
            car.hull.linearVelocity = velocity
            car.hull.angularVelocity = angular
            for w, omega in zip(car.wheels, omegas):
                w.omega = omega
            u.surf = pygame.Surface((1000, 800))
            CarRacing._render_indicators(u, 1000, 800)
            small = pygame.transform.smoothscale(u.surf, (96, 96))
            stock = np.transpose(pygame.surfarray.array3d(small), (1, 0, 2)).astype(int)
            mine = r.render(car, u.t).astype(int)
            d = np.abs(stock - mine)
            d[60:84, 40:56] = 0  # the car (stock's surface has none)
            assert d.max() <= tol and d.mean() < 0.01, (velocity, d.max(), d.mean())
    finally:
        car.hull.linearVelocity, car.hull.angularVelocity = saved[0], saved[1]
        for w, omega in zip(car.wheels, saved[2]):
            w.omega = omega
