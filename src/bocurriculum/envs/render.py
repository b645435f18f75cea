"""Fast NumPy/OpenCV renderer for CarRacing's car-centred view.

Gymnasium's ``CarRacing`` draws every frame on a 1000x800 pygame surface (anti-aliased polygons,
one Python call per polygon), flips it, draws the indicator bar and smooth-scales the result to
96x96; that is ~97% of its step time. :class:`FrameRenderer` produces the same picture directly at
the output resolution:

* the scene (road tiles, kerbs, obstacles: any 4-vertex polygons) is given once per episode as one
  ``(M, 4, 2)`` array; each frame all polygon centres are transformed by one affine map, polygons
  outside the view are culled, and the visible ones are transformed at once and drawn with one
  :func:`cv2.fillPoly` call per (layer, colour) group, in fixed-point (``shift``) coordinates;
* polygons are drawn at ``supersample`` times the output size and reduced with
  ``cv2.INTER_AREA`` (a box filter, like pygame's ``smoothscale``);
* the indicator bar is composited at the output resolution with exact (analytic) pixel coverage.

Two details keep the picture faithful. ``cv2.fillPoly`` fills overlapping contours of one call by
the even-odd rule (overlaps become holes), and Gymnasium paints later polygons over earlier ones.
:meth:`FrameRenderer.set_scene` therefore assigns each polygon a *layer*, one more than the
highest layer of the earlier polygons it overlaps; no two polygons of a layer overlap, so within a
layer polygons can be grouped by colour freely, and layers are drawn in order. Secondly, OpenCV
rasterises "fat" (a filled polygon covers every pixel its outline touches, about half a pixel
beyond the true edge): with ``edge_compensation`` the visible polygons are shrunk by that amount
before filling (an exact per-edge offset in canvas space), so areas come out right.

The view (pixel for pixel) is Gymnasium ``CarRacing-v3``'s: the car sits at 1/2 of the width and
3/4 of the height of a 1000x800 reference window, heading up, with zoom ``ZOOM * SCALE`` pixels per
metre after the first second (zooming in from ``0.1 * SCALE`` during it); any output size is that
window scaled (stock ``rgb_array`` is 600x400, ``state_pixels`` 96x96).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Sequence

import cv2
import numpy as np

__all__ = [
    "FrameRenderer",
    "render_track_map",
    "BG_COLOR",
    "GRASS_COLOR",
    "ROAD_COLOR",
    "KERB_COLORS",
]

# Gymnasium CarRacing-v3 constants (gymnasium/envs/box2d/car_racing.py).
SCALE = 6.0
ZOOM = 2.7
PLAYFIELD = 2000 / SCALE
GRASS_DIM = PLAYFIELD / 20.0
WINDOW_W, WINDOW_H = 1000, 800
BG_COLOR = (102, 204, 102)
GRASS_COLOR = (102, 230, 102)
ROAD_COLOR = (102, 102, 102)
KERB_COLORS = ((255, 255, 255), (255, 0, 0))  # even, odd tile index
# car_dynamics.py
_SIZE = 0.02
_WHEEL_R = 27
_WHEEL_W = 14
_WHEEL_WHITE = (77, 77, 77)

_SHIFT = 8  # fixed-point bits for cv2.fillPoly
_ONE = float(1 << _SHIFT)


def _as_color(color) -> tuple[int, int, int]:
    c = np.asarray(color, dtype=np.float64).reshape(3)
    # Gymnasium converts with int() (truncation); colours may be float arrays like 104.55.
    return tuple(int(max(0, min(255, int(v)))) for v in c)


def _edge_normals(p: np.ndarray, sign: float) -> np.ndarray:
    """Unit inward normals of the edges ``p[:, i] -> p[:, i+1]`` of polygons ``p`` (K, N, 2)."""
    e = np.roll(p, -1, axis=1) - p
    n = np.empty_like(e)
    n[..., 0] = -e[..., 1]
    n[..., 1] = e[..., 0]
    n *= sign
    ln = np.sqrt(n[..., 0] ** 2 + n[..., 1] ** 2)
    n /= np.maximum(ln, 1e-12)[..., None]
    return n


def _signed_area(p: np.ndarray) -> np.ndarray:
    x, y = p[..., 0], p[..., 1]
    return 0.5 * np.sum(x * np.roll(y, -1, axis=-1) - np.roll(x, -1, axis=-1) * y, axis=-1)


def _overlapping_pairs(polys: np.ndarray, eps: float) -> np.ndarray:
    """Pairs ``(i, j)``, ``i < j``, of polygons whose interiors overlap (by more than ``eps``).

    Broad phase on bounding boxes, narrow phase by separating axes (edge normals of both). For a
    non-convex polygon the test is conservative (it may report an overlap that is not there).
    """
    m = len(polys)
    if m < 2:
        return np.zeros((0, 2), dtype=np.int64)
    lo = polys.min(axis=1)
    hi = polys.max(axis=1)
    pairs = []
    chunk = max(1, 4_000_000 // m)
    for s in range(0, m, chunk):
        e = min(m, s + chunk)
        ov = (
            (lo[s:e, None, 0] < hi[None, :, 0] - eps)
            & (lo[None, :, 0] < hi[s:e, None, 0] - eps)
            & (lo[s:e, None, 1] < hi[None, :, 1] - eps)
            & (lo[None, :, 1] < hi[s:e, None, 1] - eps)
        )
        i, j = np.nonzero(ov)
        i = i + s
        keep = i < j
        pairs.append(np.stack([i[keep], j[keep]], axis=1))
    cand = np.concatenate(pairs)
    if len(cand) == 0:
        return cand
    a = polys[cand[:, 0]]
    b = polys[cand[:, 1]]
    # axes: edge normals of both polygons (not normalised: scale eps by the axis length)
    axes = np.concatenate([np.roll(a, -1, axis=1) - a, np.roll(b, -1, axis=1) - b], axis=1)
    axes = np.stack([-axes[..., 1], axes[..., 0]], axis=-1)  # (P, 8, 2)
    ln = np.sqrt((axes**2).sum(-1))
    pa = np.einsum("pkd,pvd->pkv", axes, a)
    pb = np.einsum("pkd,pvd->pkv", axes, b)
    tol = eps * ln
    separated = (pa.max(-1) <= pb.min(-1) + tol) | (pb.max(-1) <= pa.min(-1) + tol)
    separated &= ln > 0  # degenerate (zero-length) edges give no axis
    overlap = ~separated.any(axis=1)
    return cand[overlap]


def _layers(polys: np.ndarray, eps: float) -> np.ndarray:
    """Painter's layers: layer(j) = 1 + max(layer(i) for i < j overlapping j), else 0."""
    m = len(polys)
    layer = np.zeros(m, dtype=np.int64)
    pairs = _overlapping_pairs(polys, eps)
    if len(pairs) == 0:
        return layer
    order = np.lexsort((pairs[:, 0], pairs[:, 1]))
    pairs = pairs[order]
    js = pairs[:, 1]
    starts = np.flatnonzero(np.r_[True, js[1:] != js[:-1]])
    ends = np.r_[starts[1:], len(js)]
    for s, e in zip(starts.tolist(), ends.tolist()):
        j = int(js[s])
        layer[j] = int(layer[pairs[s:e, 0]].max()) + 1
    return layer


def _stock_level_loss(width: int, height: int) -> int:
    """Levels pygame's ``smoothscale`` loses on a flat 1000x800 image scaled to ``width x height``
    (fixed-point truncation: 2 for 96x96, 1 for 600x400). 0 if pygame is not available."""
    try:
        import os

        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        import pygame
    except Exception:  # pragma: no cover - pygame comes with gymnasium[box2d]
        return 0
    surf = pygame.Surface((WINDOW_W, WINDOW_H))
    surf.fill((200, 200, 200))
    out = pygame.surfarray.array3d(pygame.transform.smoothscale(surf, (width, height)))
    return int(200 - int(np.median(out)))


class FrameRenderer:
    """Draws CarRacing's car-centred view from precomputed world-space polygons.

    Args:
        width, height: output size in pixels (96x96 = stock ``state_pixels``, 600x400 = stock
            ``rgb_array``). The view is the stock 1000x800 window scaled to this size.
        supersample: polygons are drawn at ``supersample`` x the output size, then box-filtered
            down (``cv2.INTER_AREA``).
        bg_color, grass_color: playfield colour and colour of the lighter grass patches.
        zoom, scale: Gymnasium's ``ZOOM`` and ``SCALE`` (pixels per metre after the first second
            is ``zoom * scale`` in the 1000x800 reference window).
        playfield: half-size of the playfield square (outside is black).
        edge_compensation: shrink polygons by OpenCV's over-coverage before filling (see module
            docstring); costs a few microseconds per frame.
        match_stock_levels: subtract the levels pygame's ``smoothscale`` loses by truncation
            (2 at 96x96, 1 at 600x400) so flat areas equal stock's exactly.
    """

    def __init__(
        self,
        width: int = 96,
        height: int = 96,
        supersample: int = 2,
        *,
        bg_color: Sequence[int] = BG_COLOR,
        grass_color: Sequence[int] = GRASS_COLOR,
        zoom: float = ZOOM,
        scale: float = SCALE,
        playfield: float = PLAYFIELD,
        edge_compensation: bool = True,
        match_stock_levels: bool = True,
    ) -> None:
        if width < 1 or height < 1 or supersample < 1:
            raise ValueError("width, height and supersample must be positive")
        self.width = int(width)
        self.height = int(height)
        self.supersample = int(supersample)
        self.zoom = float(zoom)
        self.scale = float(scale)
        self.playfield = float(playfield)
        self.edge_compensation = bool(edge_compensation)
        self._cw = self.width * self.supersample
        self._ch = self.height * self.supersample
        self._kx = self._cw / WINDOW_W
        self._ky = self._ch / WINDOW_H
        self._canvas = np.zeros((self._ch, self._cw, 3), dtype=np.uint8)
        self._bg_template = np.empty_like(self._canvas)
        self.set_background(bg_color, grass_color)
        loss = _stock_level_loss(self.width, self.height) if match_stock_levels else 0
        self._lut = None
        if loss > 0:
            self._lut = np.clip(np.arange(256) - loss, 0, 255).astype(np.uint8)
        self._init_indicators()
        self._text_cache: OrderedDict[str, np.ndarray] = OrderedDict()
        self._font = None
        # grass patches: squares of side GRASS_DIM at even grid positions, as stock
        g = self.playfield / 20.0
        xs, ys = np.meshgrid(np.arange(-20, 20, 2), np.arange(-20, 20, 2), indexing="ij")
        x0 = (g * xs).ravel()
        y0 = (g * ys).ravel()
        self._grass = np.stack(
            [
                np.stack([x0 + g, y0], -1),
                np.stack([x0, y0], -1),
                np.stack([x0, y0 + g], -1),
                np.stack([x0 + g, y0 + g], -1),
            ],
            axis=1,
        )
        self._grass_c = self._grass.mean(axis=1)
        self._grass_r = g / math.sqrt(2.0)
        self._car = None
        self.set_scene(np.zeros((0, 4, 2)), np.zeros((0, 3), dtype=np.uint8))

    # ------------------------------------------------------------------ scene
    def set_background(self, bg_color: Sequence[int], grass_color: Sequence[int]) -> None:
        """Set the playfield and grass-patch colours (stock ``domain_randomize`` varies them)."""
        self.bg_color = _as_color(bg_color)
        self.grass_color = _as_color(grass_color)
        self._bg_template[:] = self.bg_color

    def set_scene(self, polygons: np.ndarray, colors: np.ndarray) -> None:
        """Set the polygons drawn over the grass, in drawing order (later ones on top).

        Args:
            polygons: ``(M, 4, 2)`` world coordinates (road tiles, kerbs, obstacles...).
            colors: ``(M, 3)`` RGB, uint8 or anything convertible (floats are truncated, as
                Gymnasium's ``int(c)``).
        """
        polys = np.asarray(polygons, dtype=np.float64)
        if polys.ndim != 3 or polys.shape[1:] != (4, 2):
            if polys.size == 0:
                polys = polys.reshape(0, 4, 2)
            else:
                raise ValueError(f"polygons must have shape (M, 4, 2), got {polys.shape}")
        cols = np.asarray(colors)
        if cols.shape != (len(polys), 3):
            raise ValueError(f"colors must have shape ({len(polys)}, 3), got {cols.shape}")
        cols = np.clip(np.trunc(cols.astype(np.float64)), 0, 255).astype(np.uint8)
        self._polys = polys
        self._colors = cols.copy()
        self._centres = polys.mean(axis=1) if len(polys) else np.zeros((0, 2))
        self._radii = (
            np.sqrt(((polys - self._centres[:, None, :]) ** 2).sum(-1)).max(axis=1)
            if len(polys)
            else np.zeros(0)
        )
        # orientation of each polygon (for inward normals); degenerate ones count as CCW
        self._orient = np.where(_signed_area(polys) < 0, -1.0, 1.0) if len(polys) else np.zeros(0)
        extent = float(np.abs(polys).max()) if len(polys) else 1.0
        self._layer = _layers(polys, eps=1e-9 * max(extent, 1.0))
        self._dirty = True

    def set_color(self, index: int, color) -> None:
        """Recolour polygon ``index`` (stock repaints a road tile when a wheel first touches it)."""
        c = np.asarray(_as_color(color), dtype=np.uint8)
        if not np.array_equal(self._colors[index], c):
            self._colors[index] = c
            self._dirty = True

    @property
    def colors(self) -> np.ndarray:
        """The current ``(M, 3)`` uint8 colours (read-only view)."""
        v = self._colors.view()
        v.flags.writeable = False
        return v

    def _regroup(self) -> None:
        cols = self._colors
        key_c = (cols[:, 0].astype(np.int64) << 16) | (cols[:, 1].astype(np.int64) << 8) | cols[:, 2]
        key = (self._layer << 24) | key_c
        order = np.argsort(key, kind="stable")
        self._order = order
        self._key_sorted = key[order]
        self._polys_sorted = np.ascontiguousarray(self._polys[order])
        self._centres_sorted = np.ascontiguousarray(self._centres[order])
        self._radii_sorted = self._radii[order]
        self._orient_sorted = self._orient[order]
        self._dirty = False

    # ------------------------------------------------------------- transform
    def _zoom_at(self, t: float) -> float:
        return 0.1 * self.scale * max(1.0 - t, 0.0) + self.zoom * self.scale * min(t, 1.0)

    def _view_transform(self, x: float, y: float, angle: float, t: float):
        """Affine map world -> canvas pixel (centre) coordinates: ``A @ p + b``."""
        z = self._zoom_at(t)
        a = -angle
        c, s = math.cos(a), math.sin(a)
        kx, ky = self._kx, self._ky
        # stock: screen = z R(a) (p - pos) + (W/2, H/4); flip y; scale to canvas
        a00, a01 = kx * z * c, -kx * z * s
        a10, a11 = -ky * z * s, -ky * z * c
        bx = kx * (WINDOW_W / 2) - 0.5 - (a00 * x + a01 * y)
        by = ky * (WINDOW_H - WINDOW_H / 4) - 0.5 - (a10 * x + a11 * y)
        return np.array([[a00, a01], [a10, a11]]), np.array([bx, by]), z

    def _visible(self, centres, radii, A, b, z):
        c = centres @ A.T
        c += b
        margin = radii * (z * max(self._kx, self._ky)) + 2.0
        hx = 0.5 * self._cw
        hy = 0.5 * self._ch
        return (np.abs(c[:, 0] - (hx - 0.5)) <= hx + margin) & (
            np.abs(c[:, 1] - (hy - 0.5)) <= hy + margin
        )

    def _to_fixed(self, pts: np.ndarray, A, b, orient=None, compensate=False) -> np.ndarray:
        q = pts @ A.T
        q += b
        if compensate:
            q = self._shrink(q, orient)
        q *= _ONE
        np.rint(q, out=q)
        return q.astype(np.int32)

    def _shrink(self, q: np.ndarray, orient) -> np.ndarray:
        """Offset every edge of polygons ``q`` (K, N, 2; canvas coords) inwards by OpenCV's
        over-coverage ``d = 0.5 * max(|nx|, |ny|)`` pixels (n: unit edge normal)."""
        # orientation flips under the view transform (it contains a reflection)
        sign = (-orient)[:, None] if np.ndim(orient) else -orient
        n = _edge_normals(q, 1.0)
        if np.ndim(sign):
            n *= sign[..., None]
        else:
            n *= sign
        d = np.maximum(np.abs(n[..., 0]), np.abs(n[..., 1]))
        d *= self._shrink_px
        # vertex i joins edge i-1 (prev) and edge i (next)
        na = np.roll(n, 1, axis=1)
        da = np.roll(d, 1, axis=1)
        nb, db = n, d
        det = na[..., 0] * nb[..., 1] - na[..., 1] * nb[..., 0]
        ux = da * nb[..., 1] - db * na[..., 1]
        uy = na[..., 0] * db - nb[..., 0] * da
        ok = np.abs(det) > 0.2  # near-collinear edges: fall back to averaging normals
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        ux *= inv
        uy *= inv
        bad = ~ok
        if bad.any():
            ux[bad] = 0.5 * (da * na[..., 0] + db * nb[..., 0])[bad]
            uy[bad] = 0.5 * (da * na[..., 1] + db * nb[..., 1])[bad]
        q[..., 0] += ux
        q[..., 1] += uy
        return q

    _shrink_px = 0.5

    # ---------------------------------------------------------------- render
    def render(self, car, t: float, indicators: bool = True, score: float | None = None) -> np.ndarray:
        """Render the car-centred view.

        Args:
            car: a ``gymnasium.envs.box2d.car_dynamics.Car`` (or anything with ``hull`` and
                ``wheels`` Box2D bodies shaped like it).
            t: seconds since reset (drives the zoom-in of the first second).
            indicators: draw the black indicator bar (speed, ABS, steering, angular velocity).
            score: if given, also draw it in the bar as stock does (``f"{score:04.0f}"``);
                stock always draws it, but at 96x96 it is a faint blur.

        Returns:
            ``(height, width, 3)`` uint8 RGB, a new array.
        """
        if self._dirty:
            self._regroup()
        hull = car.hull
        px, py = hull.position
        A, b, z = self._view_transform(px, py, hull.angle, t)
        canvas = self._canvas
        self._draw_background(canvas, A, b, z)
        self._draw_scene(canvas, A, b, z)
        self._draw_car(canvas, car, A, b)
        if self.supersample > 1:
            out = cv2.resize(canvas, (self.width, self.height), interpolation=cv2.INTER_AREA)
        else:
            out = canvas.copy()
        if indicators:
            self._draw_indicators(out, car)
            if score is not None:
                self._draw_score(out, score)
        if self._lut is not None:
            cv2.LUT(out, self._lut, dst=out)
        return out

    def _draw_background(self, canvas, A, b, z) -> None:
        # is the whole canvas inside the playfield? (map canvas corners back to the world)
        Ai = np.linalg.inv(A)
        corners = np.array(
            [[-0.5, -0.5], [self._cw - 0.5, -0.5], [-0.5, self._ch - 0.5], [self._cw - 0.5, self._ch - 0.5]]
        )
        w = (corners - b) @ Ai.T
        if np.abs(w).max() <= self.playfield:
            np.copyto(canvas, self._bg_template)
        else:
            canvas.fill(0)
            f = self.playfield
            field = np.array([[[f, f], [f, -f], [-f, -f], [-f, f]]])
            cv2.fillPoly(canvas, self._to_fixed(field, A, b), self.bg_color, cv2.LINE_8, _SHIFT)
        vis = self._visible(self._grass_c, self._grass_r, A, b, z)
        if vis.any():
            g = self._grass[vis]
            comp = self.edge_compensation and z * min(self._kx, self._ky) * GRASS_DIM > 4
            pts = self._to_fixed(g, A, b, orient=1.0, compensate=comp)
            cv2.fillPoly(canvas, pts, self.grass_color, cv2.LINE_8, _SHIFT)

    def _draw_scene(self, canvas, A, b, z) -> None:
        if len(self._polys_sorted) == 0:
            return
        vis = self._visible(self._centres_sorted, self._radii_sorted, A, b, z)
        idx = np.flatnonzero(vis)
        if len(idx) == 0:
            return
        comp = self.edge_compensation and z >= 0.5 * self.zoom * self.scale
        pts = self._to_fixed(
            self._polys_sorted[idx], A, b, orient=self._orient_sorted[idx], compensate=comp
        )
        keys = self._key_sorted[idx]
        cuts = np.flatnonzero(keys[1:] != keys[:-1]) + 1
        starts = [0, *cuts.tolist()]
        ends = [*cuts.tolist(), len(idx)]
        for s, e in zip(starts, ends):
            k = int(keys[s])
            color = ((k >> 16) & 255, (k >> 8) & 255, k & 255)
            cv2.fillPoly(canvas, pts[s:e], color, cv2.LINE_8, _SHIFT)

    # ------------------------------------------------------------------- car
    def _car_geometry(self, car):
        if self._car is not None and self._car[0] is car:
            return self._car[1]
        wheel_local = np.array(car.wheels[0].fixtures[0].shape.vertices, dtype=np.float64)
        hull_local = [np.array(f.shape.vertices, dtype=np.float64) for f in car.hull.fixtures]
        wheel_colors = [tuple(int(c * 255) for c in w.color) for w in car.wheels]
        geo = {
            "wheel": wheel_local,
            "hull": hull_local,
            "hull_orient": [1.0 if _signed_area(h) >= 0 else -1.0 for h in hull_local],
            "wheel_orient": 1.0 if _signed_area(wheel_local) >= 0 else -1.0,
            "wheel_colors": wheel_colors,
        }
        self._car = (car, geo)
        return geo

    def _draw_car(self, canvas, car, A, b) -> None:
        geo = self._car_geometry(car)
        comp = self.edge_compensation and self._zoom_at_last >= 0.5 * self.zoom * self.scale if False else False
        wheels = car.wheels
        nw = len(wheels)
        # per-wheel world transform
        st = np.empty((nw, 4))
        stripes = []
        for i, w in enumerate(wheels):
            pos = w.position
            ang = w.angle
            st[i] = (pos[0], pos[1], math.cos(ang), math.sin(ang))
            ph = w.phase
            s1, s2 = math.sin(ph), math.sin(ph + 1.2)
            if s1 > 0 and s2 > 0:
                continue
            c1, c2 = math.cos(ph), math.cos(ph + 1.2)
            if s1 > 0:
                c1 = math.copysign(1.0, c1) if c1 != 0 else 0.0
            if s2 > 0:
                c2 = math.copysign(1.0, c2) if c2 != 0 else 0.0
            stripes.append((i, c1, c2))
        wl = geo["wheel"]  # (V, 2)
        wx = st[:, None, 0] + st[:, None, 2] * wl[None, :, 0] - st[:, None, 3] * wl[None, :, 1]
        wy = st[:, None, 1] + st[:, None, 3] * wl[None, :, 0] + st[:, None, 2] * wl[None, :, 1]
        wpts = np.stack([wx, wy], axis=-1)
        colors = geo["wheel_colors"]
        if all(c == colors[0] for c in colors):
            cv2.fillPoly(canvas, self._to_fixed(wpts, A, b), colors[0], cv2.LINE_8, _SHIFT)
        else:
            pts = self._to_fixed(wpts, A, b)
            for i in range(nw):
                cv2.fillPoly(canvas, pts[i : i + 1], colors[i], cv2.LINE_8, _SHIFT)
        if stripes:
            ww, wr = _WHEEL_W * _SIZE, _WHEEL_R * _SIZE
            sp = np.empty((len(stripes), 4, 2))
            for k, (i, c1, c2) in enumerate(stripes):
                x0, y0, c, s = st[i]
                loc = ((-ww, wr * c1), (ww, wr * c1), (ww, wr * c2), (-ww, wr * c2))
                for v, (lx, ly) in enumerate(loc):
                    sp[k, v, 0] = x0 + c * lx - s * ly
                    sp[k, v, 1] = y0 + s * lx + c * ly
            cv2.fillPoly(canvas, self._to_fixed(sp, A, b), _WHEEL_WHITE, cv2.LINE_8, _SHIFT)
        hull = car.hull
        hp = hull.position
        ha = hull.angle
        c, s = math.cos(ha), math.sin(ha)
        M = A @ np.array([[c, -s], [s, c]])
        off = A @ np.array([hp[0], hp[1]]) + b
        color = tuple(int(v * 255) for v in hull.color)
        for h in geo["hull"]:
            q = h @ M.T
            q += off
            q *= _ONE
            np.rint(q, out=q)
            cv2.fillConvexPoly(canvas, q.astype(np.int32), color, cv2.LINE_8, _SHIFT)

    _zoom_at_last = 0.0

    # ------------------------------------------------------------ indicators
    def _init_indicators(self) -> None:
        W, H = self.width, self.height
        self._sx = W / WINDOW_W  # stock pixel edge -> output pixel edge
        self._sy = H / WINDOW_H
        self._cols = np.arange(W, dtype=np.float64)
        s = WINDOW_W / 40.0
        # the black bar covers stock rows [700, 800) (pygame fills inclusive of integer corners)
        self._bar_top = WINDOW_H - 5 * (WINDOW_H / 40.0)
        self._bar_row0 = int(math.floor(self._bar_top * self._sy))
        # vertical indicators: places 5 (speed), 7..10 (wheel omegas)
        places = np.array([5, 7, 8, 9, 10], dtype=np.float64)
        self._vcols = self._coverage(places * s, (places + 1) * s + 1, self._sx, W)
        self._vcolors = np.array(
            [(255, 255, 255), (0, 0, 255), (0, 0, 255), (51, 0, 255), (51, 0, 255)], np.float64
        )

    @staticmethod
    def _coverage(lo, hi, k, n) -> np.ndarray:
        """Fraction of each of ``n`` output pixels covered by stock-pixel-edge ranges [lo, hi)."""
        lo = np.clip(np.asarray(lo, np.float64) * k, 0, n)
        hi = np.clip(np.asarray(hi, np.float64) * k, 0, n)
        j = np.arange(n, dtype=np.float64)
        return np.clip(np.minimum(j + 1, hi[:, None]) - np.maximum(j, lo[:, None]), 0.0, 1.0)

    def _draw_indicators(self, out: np.ndarray, car) -> None:
        H = self.height
        sx, sy = self._sx, self._sy
        h = WINDOW_H / 40.0
        s = WINDOW_W / 40.0
        hull = car.hull
        v = hull.linearVelocity
        speed = math.sqrt(v[0] * v[0] + v[1] * v[1])
        wheels = car.wheels
        vals = [speed] + [w.omega for w in wheels[:4]]
        scales = [0.02, 0.01, 0.01, 0.01, 0.01]
        # vertical bars: stock rows from trunc(H - h - h*val) to trunc(H - h) inclusive
        tops, bots, use = [], [], []
        for val, k in zip(vals, scales):
            if abs(val) > 1e-4:
                y0 = WINDOW_H - (h + h * k * val)
                y1 = WINDOW_H - h
                lo, hi = min(y0, y1), max(y0, y1)
                tops.append(math.floor(lo) if lo >= 0 else math.ceil(lo))
                bots.append(math.floor(hi) + 1)
                use.append(True)
            else:
                tops.append(0.0)
                bots.append(0.0)
                use.append(False)
        # horizontal bars: steering (place 20), angular velocity (place 30), rows [720, 761)
        steer = wheels[0].joint.angle
        angv = hull.angularVelocity
        hbars = []
        for val, place, k, color in (
            (steer, 20, -10.0, (0.0, 255.0, 0.0)),
            (angv, 30, -0.8, (255.0, 0.0, 0.0)),
        ):
            if abs(val) > 1e-4:
                x0, x1 = place * s, (place + k * val) * s
                lo, hi = min(x0, x1), max(x0, x1)
                hbars.append((math.trunc(lo), math.trunc(hi) + 1, color))
        top_row = self._bar_row0
        if any(use):
            ymin = min(t for t, u in zip(tops, use) if u)
            top_row = min(top_row, max(0, int(math.floor(ymin * sy))))
        n_rows = H - top_row
        region = out[top_row:].astype(np.float32)
        # black bar
        bar_cov = self._coverage([self._bar_top], [WINDOW_H], sy, H)[0, top_row:]
        if not np.all((bar_cov == 0) | (bar_cov == 1)):
            region *= (1.0 - bar_cov)[:, None, None]
        else:
            region[bar_cov == 1] = 0.0
        # additive composition of disjoint rectangles over black, drawn in stock order
        rows = []
        cols = []
        colors = []
        for i in range(5):
            if use[i]:
                rows.append((tops[i], bots[i]))
                cols.append(self._vcols[i])
                colors.append(self._vcolors[i])
        if hbars:
            hc = self._coverage([hb[0] for hb in hbars], [hb[1] for hb in hbars], sx, self.width)
            for k, hb in enumerate(hbars):
                rows.append((WINDOW_H - 4 * h, WINDOW_H - 2 * h + 1))
                cols.append(hc[k])
                colors.append(np.array(hb[2]))
        if rows:
            r = np.array(rows, dtype=np.float64)
            rc = self._coverage(r[:, 0], r[:, 1], sy, H)[:, top_row:]  # (K, n_rows)
            cc = np.array(cols)  # (K, W)
            col = np.array(colors, dtype=np.float64)  # (K, 3)
            # pixels covered by a bar: composite over what is there ("over" per bar, in order)
            for k in range(len(rows)):
                a = (rc[k][:, None] * cc[k][None, :]).astype(np.float32)
                nz_r = np.flatnonzero(rc[k])
                nz_c = np.flatnonzero(cc[k])
                if len(nz_r) == 0 or len(nz_c) == 0:
                    continue
                r0, r1 = nz_r[0], nz_r[-1] + 1
                c0, c1 = nz_c[0], nz_c[-1] + 1
                aa = a[r0:r1, c0:c1, None]
                sub = region[r0:r1, c0:c1]
                sub *= 1.0 - aa
                sub += aa * col[k].astype(np.float32)
        np.rint(region, out=region)
        out[top_row:] = region.astype(np.uint8)
        del n_rows

    # ----------------------------------------------------------------- score
    def _draw_score(self, out: np.ndarray, score: float) -> None:
        text = f"{score:04.0f}"
        patch = self._text_cache.get(text)
        if patch is None:
            patch = self._render_text(text)
            self._text_cache[text] = patch
            if len(self._text_cache) > 256:
                self._text_cache.popitem(last=False)
        else:
            self._text_cache.move_to_end(text)
        if patch is None:
            return
        r0, c0, p = patch
        h, w = p.shape[:2]
        sub = out[r0 : r0 + h, c0 : c0 + w]
        # the text box is opaque black with white glyphs; stock draws it last
        a = p[..., 3:4]
        sub[:] = np.rint(sub * (1.0 - a) + p[..., :3]).astype(np.uint8)

    def _render_text(self, text: str):
        """Stock draws the score with pygame's default font, size 42, white on black, centred at
        (60, 725) of the 1000x800 window; reproduce it once per distinct string, box-filtered to
        the output size. Returns (row0, col0, RGBA float patch) or None without pygame."""
        try:
            import os

            os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
            import pygame
        except Exception:  # pragma: no cover
            return None
        if self._font is None:
            pygame.font.init()
            self._font = pygame.font.Font(pygame.font.get_default_font(), 42)
        surf = self._font.render(text, True, (255, 255, 255), (0, 0, 0))
        tw, th = surf.get_size()
        x0 = int(round(60 - tw / 2))  # pygame Rect.center rounding
        y0 = int(round(WINDOW_H - WINDOW_H * 2.5 / 40.0 - th / 2))
        rgb = pygame.surfarray.array3d(surf).transpose(1, 0, 2).astype(np.float64)
        # place on a stock-resolution strip aligned to output pixel boundaries
        sx, sy = self._sx, self._sy
        c0 = max(0, int(math.floor(max(x0, 0) * sx)))
        c1 = min(self.width, int(math.ceil((x0 + tw) * sx)))
        r0 = max(0, int(math.floor(max(y0, 0) * sy)))
        r1 = min(self.height, int(math.ceil((y0 + th) * sy)))
        if c1 <= c0 or r1 <= r0:
            return None
        # exact area weights from stock pixels to output pixels (separable)
        xs = np.arange(tw) + x0
        ys = np.arange(th) + y0
        wx = self._coverage(xs, xs + 1, sx, self.width)[:, c0:c1]  # (tw, nc)
        wy = self._coverage(ys, ys + 1, sy, self.height)[:, r0:r1]  # (th, nr)
        rgb_o = np.einsum("yr,xc,yxd->rcd", wy, wx, rgb)
        alpha = np.einsum("yr,xc->rc", wy, wx)
        patch = np.concatenate([rgb_o, alpha[..., None]], axis=-1).astype(np.float32)
        return r0, c0, patch


def render_track_map(
    polygons: np.ndarray,
    colors: np.ndarray,
    size: tuple[int, int] = (800, 800),
    *,
    extent: float | None = None,
    bg_color: Sequence[int] = BG_COLOR,
    grass_color: Sequence[int] = GRASS_COLOR,
    grass: bool = True,
    supersample: int = 3,
    playfield: float = PLAYFIELD,
) -> np.ndarray:
    """Full top-down map of the playfield (grass, road, kerbs, obstacles), north up.

    Args:
        polygons, colors: as :meth:`FrameRenderer.set_scene`.
        size: ``(width, height)`` of the image.
        extent: half-size of the square world region shown (default: the whole playfield).
        grass: draw the lighter grass patches.
        supersample: anti-aliasing factor.

    Returns:
        ``(height, width, 3)`` uint8 RGB.
    """
    width, height = size
    ss = int(supersample)
    ext = float(extent if extent is not None else playfield)
    cw, ch = width * ss, height * ss
    k = min(cw, ch) / (2 * ext)
    A = np.array([[k, 0.0], [0.0, -k]])
    b = np.array([cw / 2 - 0.5, ch / 2 - 0.5])
    canvas = np.zeros((ch, cw, 3), np.uint8)

    def fixed(p):
        q = np.asarray(p, np.float64) @ A.T + b
        return np.rint(q * _ONE).astype(np.int32)

    f = playfield
    cv2.fillPoly(canvas, fixed([[[f, f], [f, -f], [-f, -f], [-f, f]]]), _as_color(bg_color), cv2.LINE_8, _SHIFT)
    if grass:
        g = playfield / 20.0
        sq = []
        for x in range(-20, 20, 2):
            for y in range(-20, 20, 2):
                sq.append([(g * x + g, g * y), (g * x, g * y), (g * x, g * y + g), (g * x + g, g * y + g)])
        cv2.fillPoly(canvas, fixed(sq), _as_color(grass_color), cv2.LINE_8, _SHIFT)
    polys = np.asarray(polygons, np.float64).reshape(-1, 4, 2)
    cols = np.clip(np.trunc(np.asarray(colors, np.float64)), 0, 255).astype(np.uint8).reshape(-1, 3)
    if len(polys):
        layer = _layers(polys, eps=1e-9 * max(1.0, float(np.abs(polys).max())))
        key = (layer << 24) | (cols[:, 0].astype(np.int64) << 16) | (cols[:, 1].astype(np.int64) << 8) | cols[:, 2]
        order = np.argsort(key, kind="stable")
        pts = fixed(polys[order])
        ks = key[order]
        cuts = [0, *(np.flatnonzero(ks[1:] != ks[:-1]) + 1).tolist(), len(ks)]
        for s, e in zip(cuts[:-1], cuts[1:]):
            kk = int(ks[s])
            cv2.fillPoly(canvas, pts[s:e], ((kk >> 16) & 255, (kk >> 8) & 255, kk & 255), cv2.LINE_8, _SHIFT)
    if ss > 1:
        canvas = cv2.resize(canvas, (width, height), interpolation=cv2.INTER_AREA)
    return canvas
