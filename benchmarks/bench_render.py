"""``FrameRenderer`` (``bocurriculum.envs.render``): its speed and its difference to stock frames.

The measurements behind docs/renderer-notes.md: CPU time per frame for each ``supersample``
along a drive of stock ``CarRacing-v3`` physics with its own drawing switched off, against the
stock step (and, at supersample 2, the OpenCV rasteriser the compiled one replaced, in the same
run); and the mean absolute difference to stock observations over scripted drives.

    taskset -c 1 .venv/bin/python benchmarks/bench_render.py      # ~30 s on one core
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from bocurriculum import numerics

numerics.apply()  # the pins before the renderer's Numba kernels load
from bocurriculum.envs.render import FrameRenderer


def _stock_scene(env) -> tuple[np.ndarray, np.ndarray]:
    road_poly = env.unwrapped.road_poly
    polys = np.array([np.asarray(p, dtype=np.float64) for p, _ in road_poly])
    colors = np.array([np.asarray(c, dtype=np.float64) for _, c in road_poly])
    return polys, colors


def _scripted_action(i: int) -> np.ndarray:
    return np.array([0.5 * math.sin(i / 15.0), 0.3 if i < 100 else 0.1, 0.0])


def _compare_with_stock(seeds, steps: int, supersample: int) -> np.ndarray:
    """Mean absolute difference per frame and channel, ``(frames, 3)``, between stock
    ``CarRacing-v3`` observations and this renderer along a scripted drive."""
    import gymnasium as gym

    diffs = []
    for seed in seeds:
        env = gym.make("CarRacing-v3")
        obs, _ = env.reset(seed=seed)
        u = env.unwrapped
        r = FrameRenderer(96, 96, supersample)
        r.set_scene(*_stock_scene(env))
        score = u.reward
        for i in range(steps + 1):
            if i:
                obs, *_ = env.step(_scripted_action(i - 1))
                score = u.reward + 0.1  # stock shows the return before the step's -0.1
                for k, (_, c) in enumerate(u.road_poly):
                    r.set_color(k, c)
            mine = r.render(u.car, u.t, score=score)
            d = np.abs(mine.astype(np.int16) - obs.astype(np.int16))
            diffs.append(d.reshape(-1, 3).mean(axis=0))
        env.close()
    return np.array(diffs)


def _time_renders(supersample: int, frames: int, size=(96, 96), score: bool = False, seed=0,
                  raster: str = "compiled"):
    """CPU times (s) per frame of ``render`` and of the physics step, along a drive of the
    stock physics with its own rendering switched off (as an environment would use it)."""
    import time

    import gymnasium as gym

    env = gym.make("CarRacing-v3")
    env.reset(seed=seed)
    u = env.unwrapped
    blank = np.zeros((96, 96, 3), np.uint8)
    r = FrameRenderer(size[0], size[1], supersample, raster=raster)

    def new_episode():
        u._render = lambda mode: blank  # physics only
        r.set_scene(*_stock_scene(env))
        return [c for _, c in u.road_poly], r.colors.copy()

    tile_colors, known = new_episode()
    times, physics = [], []
    clock = time.thread_time
    for i in range(frames):
        t0 = clock()
        _, _, term, trunc, _ = env.step(np.array([0.6 * math.sin(i / 25.0), 0.5, 0.0]))
        physics.append(clock() - t0)
        # stock repaints touched tiles in place; an environment calls set_color for those
        now = np.array(tile_colors).astype(np.uint8)
        for k in np.flatnonzero((now != known).any(axis=1)):
            r.set_color(k, now[k])
        known = now
        t0 = clock()
        r.render(u.car, u.t, score=u.reward if score else None)
        times.append(clock() - t0)
        if term or trunc:
            env.reset()
            tile_colors, known = new_episode()
    env.close()
    return np.array(times), np.array(physics)


def _time_stock(steps: int, seed: int = 0) -> np.ndarray:
    """CPU time (s) of stock ``CarRacing-v3`` steps (physics + its pygame rendering)."""
    import time

    import gymnasium as gym

    env = gym.make("CarRacing-v3")
    env.reset(seed=seed)
    out = []
    for i in range(steps):
        t0 = time.thread_time()
        env.step(np.array([0.6 * math.sin(i / 25.0), 0.5, 0.0]))
        out.append(time.thread_time() - t0)
    env.close()
    return np.array(out)


def _main(argv=None) -> None:
    """Speed of the renderer and its difference to stock CarRacing-v3 (the numbers in
    docs/renderer-notes.md)."""
    import argparse
    import warnings

    p = argparse.ArgumentParser(description=_main.__doc__)
    p.add_argument("--supersample", type=int, nargs="+", default=[1, 2, 3, 4])
    p.add_argument("--frames", type=int, default=1200, help="frames timed per supersample")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4, 5])
    p.add_argument("--steps", type=int, default=110, help="steps compared per seed")
    args = p.parse_args(argv)
    warnings.filterwarnings("ignore", module="gymnasium")
    cv2.setNumThreads(1)
    us = 1e6
    stock = _time_stock(200)
    runs = {ss: _time_renders(ss, args.frames) for ss in args.supersample}
    stock = np.concatenate([stock, _time_stock(200)])  # before and after
    times = {ss: t for ss, (t, _) in runs.items()}
    physics = np.concatenate([ph for _, ph in runs.values()])
    t_s = _time_renders(2, args.frames, score=True)[0]
    t_cv = _time_renders(2, args.frames, raster="opencv")[0]  # the reference rasteriser
    t_v = _time_renders(2, 100, size=(600, 400))[0]
    st, ph = np.median(stock), np.median(physics)
    print(f"CPU time per step/frame, median / mean (us), {args.frames} frames:")
    print(f"  stock CarRacing-v3 step (physics + pygame) {st * us:6.0f} / {stock.mean() * us:6.0f}")
    print(
        f"  physics alone (stock step, render off)     {ph * us:6.0f} / {physics.mean() * us:6.0f}"
    )
    for ss, t in times.items():
        tm = np.median(t)
        print(
            f"  FrameRenderer 96x96, supersample {ss}          {tm * us:6.0f} / {t.mean() * us:6.0f}"
            f"   -> physics + render {st / (ph + tm):4.1f}x faster than stock"
        )
    print(
        f"  ... supersample 2 with the score text      {np.median(t_s) * us:6.0f} / {t_s.mean() * us:6.0f}"
    )
    if 2 in times:
        print(
            f"  ... supersample 2, raster='opencv'         {np.median(t_cv) * us:6.0f} / {t_cv.mean() * us:6.0f}"
            f"   -> the compiled raster is {np.median(t_cv) / np.median(times[2]):4.2f}x faster"
        )
    print(
        f"  FrameRenderer 600x400, supersample 2       {np.median(t_v) * us:6.0f} / {t_v.mean() * us:6.0f}"
    )
    print(f"mean |ours - stock| (levels) over seeds {args.seeds}, {args.steps + 1} frames each:")
    for ss in args.supersample:
        d = _compare_with_stock(args.seeds, args.steps, ss)
        zoom = np.concatenate([d[k : k + 50] for k in range(0, len(d), args.steps + 1)])
        print(
            f"  supersample {ss}: all {d.mean():.3f}  RGB {np.round(d.mean(axis=0), 3).tolist()}"
            f"  zoom-in (t<1) {zoom.mean():.3f}  worst frame {d.mean(axis=1).max():.3f}"
        )


if __name__ == "__main__":
    _main()
