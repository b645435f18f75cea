"""The compiled rasteriser against OpenCV, pixel for pixel: ``cv2.fillPoly`` on random polygons
(on the canvas, around it and far outside), ``cv2.resize(INTER_AREA)`` at half size, and whole
frames of the renderer drawn both ways along drives."""

from __future__ import annotations

from fractions import Fraction

import cv2
import gymnasium as gym
import numpy as np
import pytest

import bocurriculum  # noqa: F401
from bocurriculum.envs import ENV_ID
from bocurriculum.envs import render as render_module
from bocurriculum.envs.raster import downscale_palette, draw_calls, sort_groups, transform_points
from bocurriculum.envs.render import FrameRenderer, _transform_arithmetic
from bocurriculum.envs.scripted import TrackFollower


def _random_polygons(rng, h, w):
    k = int(rng.integers(1, 8))
    n = int(rng.choice([2, 3, 4, 4, 5, 8, 20]))
    mode = int(rng.integers(0, 4))
    if mode == 0:  # on and around the canvas
        xy = rng.uniform(-0.2, 1.2, size=(k, n, 2)) * [w, h]
    elif mode == 1:  # mostly outside it
        xy = rng.uniform(-3, 4, size=(k, n, 2)) * [w, h]
    elif mode == 2:  # small shapes near the borders (the clipped-outline cases)
        c = rng.uniform(-0.3, 1.3, size=(k, 1, 2)) * [w, h]
        xy = c + rng.normal(0, rng.uniform(0.5, 20), size=(k, n, 2))
    else:  # far away
        xy = rng.uniform(-1e4, 1e4, size=(k, n, 2))
    if rng.random() < 0.3:  # vertices on half pixels: rounding ties
        xy = np.round(xy * 2) / 2
    return np.round(xy * 256).astype(np.int32)


@pytest.mark.parametrize("seed", range(4))
def test_fill_matches_opencv(seed):
    rng = np.random.default_rng(seed)
    for _ in range(1500):
        h, w = int(rng.integers(1, 120)), int(rng.integers(1, 120))
        pts = _random_polygons(rng, h, w)
        ref = np.zeros((h, w), np.uint8)
        cv2.fillPoly(ref, pts, 9, cv2.LINE_8, 8)
        got = np.zeros((h, w), np.uint8)
        draw_calls(got, pts.reshape(-1, 2), np.array([[0, *pts.shape[:2], 9]], np.int64))
        np.testing.assert_array_equal(got, ref, err_msg=f"{h}x{w} polygons {pts.tolist()}")


def test_calls_paint_in_order():
    """Several calls on one canvas: each is a separate fillPoly, later ones on top."""
    rng = np.random.default_rng(7)
    for _ in range(300):
        h, w = int(rng.integers(5, 80)), int(rng.integers(5, 80))
        ref = np.full((h, w), 3, np.uint8)
        got = ref.copy()
        parts, calls, start = [], [], 0
        for value in rng.integers(0, 256, size=int(rng.integers(1, 6))).tolist():
            pts = _random_polygons(rng, h, w)
            cv2.fillPoly(ref, pts, value, cv2.LINE_8, 8)
            parts.append(pts.reshape(-1, 2))
            calls.append((start, *pts.shape[:2], value))
            start += pts.shape[0] * pts.shape[1]
        draw_calls(got, np.concatenate(parts), np.array(calls, np.int64))
        np.testing.assert_array_equal(got, ref)


def test_downscale_matches_inter_area():
    rng = np.random.default_rng(3)
    for _ in range(100):
        h, w = int(rng.integers(1, 60)), int(rng.integers(1, 60))
        palette = rng.integers(0, 256, size=(256, 3), dtype=np.uint8)
        index = rng.integers(0, 256, size=(2 * h, 2 * w), dtype=np.uint8)
        ref = cv2.resize(palette[index], (w, h), interpolation=cv2.INTER_AREA)
        got = np.empty((h, w, 3), np.uint8)
        downscale_palette(index, palette, got)
        np.testing.assert_array_equal(got, ref)


@pytest.mark.parametrize(
    ("size", "supersample"), [((96, 96), 2), ((96, 96), 1), ((64, 48), 3), ((600, 400), 2)]
)
def test_frames_match_opencv_raster(size, supersample):
    """The renderer draws the same frames with either rasteriser, along a drive with obstacles,
    the zoom-in of the first second and a car leaving the track."""
    env = gym.make(ENV_ID, obs_type="state", obstacle_prob=0.2, turn_rate=0.5)
    u = env.unwrapped
    renderers = [FrameRenderer(*size, supersample, raster=r) for r in ("compiled", "opencv")]
    for seed in (0, 1):
        env.reset(seed=seed)
        for r in renderers:
            r.set_scene(u.scene_polygons, u.scene_colors)
        driver = TrackFollower(u, speed=45.0, lateral=0.6 * seed)
        rng = np.random.default_rng(seed)
        for step in range(160):
            if step % 10 == 5:  # a tile repainted (stock: a wheel touches it), new colours
                centres = np.asarray(u.scene_polygons).mean(axis=1)
                near = np.argsort(((centres - u.car.hull.position) ** 2).sum(1))[:8]
                tile = int(rng.choice(near))
                color = tuple(rng.integers(0, 256, 3).tolist())
                for r in renderers:
                    r.set_color(tile, color)
            if step == 100:
                for r in renderers:
                    r.set_background((90, 180, 90), (110, 240, 100))
            if step % 3 == 0:
                a, b = (r.render(u.car, u.t, score=float(step)) for r in renderers)
                np.testing.assert_array_equal(a, b, err_msg=f"seed {seed} step {step}")
            if any(env.step(driver())[2:4]):
                break


def test_palette_overflow_falls_back_to_opencv():
    """A frame with more than 256 colours is drawn with OpenCV (the same picture)."""
    env = gym.make(ENV_ID, obs_type="state")
    u = env.unwrapped
    env.reset(seed=0)
    polys = np.asarray(u.scene_polygons)
    colors = np.stack([np.arange(len(polys)) % 256, np.arange(len(polys)) // 256 * 40,
                       np.full(len(polys), 7)], 1)
    renderers = [FrameRenderer(raster=r) for r in ("compiled", "opencv")]
    for r in renderers:
        r.set_scene(polys, colors)
    for _ in range(30):
        env.step(np.array([0.0, 0.5, 0.0], np.float32))
    # a zoomed-out view (t = 0) shows hundreds of tiles, each its own colour
    a, b = (r.render(u.car, 0.0) for r in renderers)
    np.testing.assert_array_equal(a, b)
    assert not renderers[0]._palette_ids  # the palette was given up for this frame


def test_raster_option_is_checked():
    with pytest.raises(ValueError, match="raster must be 'compiled' or 'opencv'"):
        FrameRenderer(raster="pygame")


def _fma_exact(a: float, b: float, c: float) -> float:
    return float(Fraction(a) * Fraction(b) + Fraction(c))  # rounded once


def test_transform_arithmetic_both_ways():
    """``transform_points`` computes ``fma(m00, x, m01 y) + m02`` (fused) or
    ``m00 x + m01 y + m02`` (plain), each exactly, on any machine."""
    rng = np.random.default_rng(5)
    pts = rng.uniform(-400, 400, (200, 2))
    m = rng.uniform(-60, 60, (2, 3))
    fused, plain = np.empty_like(pts), np.empty_like(pts)
    transform_points(pts, m, True, fused)
    transform_points(pts, m, False, plain)
    for (x, y), f, p in zip(pts.tolist(), fused.tolist(), plain.tolist()):
        for k in range(2):
            a, b, c = m[k].tolist()
            assert f[k] == _fma_exact(a, x, b * y) + c
            assert p[k] == a * x + b * y + c
    assert (fused != plain).any()  # the two really differ somewhere


def test_probe_matches_opencv():
    """The renderer's probe names the arithmetic ``cv2.transform`` really does here."""
    fused = _transform_arithmetic()
    if fused is None:  # then the renderer keeps OpenCV (test_unknown_arithmetic_keeps_opencv)
        pytest.skip("cv2.transform's arithmetic is neither of the two known ones here")
    rng = np.random.default_rng(9)
    pts = rng.uniform(-400, 400, (1000, 2))
    m = rng.uniform(-60, 60, (2, 3))
    got = np.empty_like(pts)
    transform_points(pts, m, fused, got)
    np.testing.assert_array_equal(got, cv2.transform(pts[:, None], m)[:, 0])


def test_unknown_arithmetic_keeps_opencv(monkeypatch):
    """Where neither arithmetic reproduces cv2.transform the renderer draws with OpenCV."""
    monkeypatch.setattr(render_module, "_ARITHMETIC", [None])
    r = FrameRenderer()
    assert r.raster == "compiled" and not r._compiled
    env = gym.make(ENV_ID, obs_type="state")
    env.reset(seed=0)
    u = env.unwrapped
    r.set_scene(u.scene_polygons, u.scene_colors)
    ref = FrameRenderer(raster="opencv")
    ref.set_scene(u.scene_polygons, u.scene_colors)
    np.testing.assert_array_equal(r.render(u.car, 2.0), ref.render(u.car, 2.0))


def test_views_at_the_playfield_edge():
    """Views that reach past the playfield (black, with the field square and clipped grass),
    and far outside it, during and after the zoom-in."""
    env = gym.make(ENV_ID, obs_type="state")
    env.reset(seed=2)
    u = env.unwrapped
    renderers = [FrameRenderer(raster=r) for r in ("compiled", "opencv")]
    for r in renderers:
        r.set_scene(u.scene_polygons, u.scene_colors)
    edge = renderers[0].playfield
    rng = np.random.default_rng(0)
    for _ in range(60):
        x, y = rng.uniform(-1.3, 1.3, 2) * edge
        u.car.hull.position = (float(x), float(y))
        u.car.hull.angle = float(rng.uniform(-7, 7))
        t = float(rng.choice([0.0, 0.3, 0.8, 5.0]))
        a, b = (r.render(u.car, t) for r in renderers)
        np.testing.assert_array_equal(a, b)


def test_sort_groups_is_numpys_stable_sort():
    rng = np.random.default_rng(4)
    for n in (0, 1, 2, 7, 300, 2000):
        key = rng.integers(0, 12, n).astype(np.int64) << 24 | rng.integers(0, 3, n)
        order, rank, starts = (np.empty(n, np.int64) for _ in range(3))
        g = sort_groups(key, order, rank, starts)
        ref = np.argsort(key, kind="stable")
        np.testing.assert_array_equal(order, ref)
        np.testing.assert_array_equal(rank[ref], np.arange(n))
        ks = key[ref]
        runs = np.flatnonzero(np.r_[True, ks[1:] != ks[:-1]]) if n else []
        np.testing.assert_array_equal(starts[:g], runs)


def _pair(**kwargs):
    return [FrameRenderer(**kwargs, raster=r) for r in ("compiled", "opencv")]


def _on_track(seed=0, steps=60):
    env = gym.make(ENV_ID, obs_type="state")
    env.reset(seed=seed)
    u = env.unwrapped
    driver = TrackFollower(u, speed=40.0)
    for _ in range(steps):
        env.step(driver())
    return env, u


def _same(renderers, car, t, **kwargs):
    a, b = (r.render(car, t, **kwargs) for r in renderers)
    np.testing.assert_array_equal(a, b)


def test_frames_after_a_palette_overflow_and_palette_resets():
    """After a frame that needed OpenCV, and across palette restarts (more than 192 colours
    seen over several frames), the compiled frames stay the OpenCV ones."""
    _env, u = _on_track()
    polys = np.asarray(u.scene_polygons)
    renderers = _pair()
    for r in renderers:
        r.set_scene(polys, np.stack([np.arange(len(polys)) % 254, np.full(len(polys), 7),
                                     np.full(len(polys), 7)], 1))
    for t in (0.0, 0.0, 0.2, 3.0, 3.0):  # t = 0 shows the whole track: > 256 colours
        _same(renderers, u.car, t)
    rng = np.random.default_rng(1)
    centres = polys.mean(axis=1)
    near = np.argsort(((centres - u.car.hull.position) ** 2).sum(1))[:12]
    for frame in range(40):  # ~10 new colours a frame: the palette restarts every ~19 frames
        for tile in rng.choice(near, 10):
            color = tuple(rng.integers(0, 256, 3).tolist())
            for r in renderers:
                r.set_color(int(tile), color)
        _same(renderers, u.car, 3.0)


def test_indicator_variants():
    """No bar; a bar that does not cover whole output rows (90 rows); a speed bar reaching
    above the black bar; with and without the score."""
    _env, u = _on_track()
    for size in ((96, 96), (96, 90)):
        renderers = _pair(width=size[0], height=size[1])
        for r in renderers:
            r.set_scene(u.scene_polygons, u.scene_colors)
        _same(renderers, u.car, 3.0, indicators=False)
        _same(renderers, u.car, 3.0, score=12.0)
        _same(renderers, u.car, 3.0)
        u.car.hull.linearVelocity = (260.0, 40.0)  # speed above ~200
        _same(renderers, u.car, 3.0)
        _same(renderers, u.car, 3.0, score=7.0)
        u.car.hull.linearVelocity = (10.0, 0.0)


def test_mixed_wheel_colours_and_supersample_4():
    """Wheels of two colours (one fill each, as the OpenCV path does, even where two of one
    colour overlap), and the 4x supersampled view."""
    _env, u = _on_track()
    wheels = u.car.wheels
    for w, c in zip(wheels, [(0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.2, 0.2, 0.8), (0.2, 0.2, 0.8)]):
        w.color = c
    for size, ss in (((600, 400), 2), ((96, 96), 4)):
        renderers = _pair(width=size[0], height=size[1], supersample=ss)
        for r in renderers:
            r.set_scene(u.scene_polygons, u.scene_colors)
        _same(renderers, u.car, 0.5)
        _same(renderers, u.car, 5.0)
        wheels[1].position = wheels[0].position + (0.3, 0.2)  # two black wheels overlap
        _same(renderers, u.car, 0.5)
        _same(renderers, u.car, 5.0)


@pytest.mark.filterwarnings("ignore:invalid value encountered in cast")  # NumPy, OpenCV path
def test_far_out_coordinates_and_bad_poses():
    """Vertices beyond int32 in fixed point are cast as NumPy casts them; a NaN pose raises as
    on the OpenCV path."""
    _env, u = _on_track()
    for playfield in (1e7, 1e8):
        renderers = _pair(playfield=playfield)
        for r in renderers:
            r.set_scene(u.scene_polygons, u.scene_colors)
        u.car.hull.position = (playfield - 20.0, 3.0)
        for t in (0.0, 5.0):
            _same(renderers, u.car, t)
    u.car.hull.position = (float("nan"), 0.0)
    for r in _pair():
        with pytest.raises(ValueError):
            r.render(u.car, 2.0)
