"""Fast renderer for CarRacing's car-centred view (compiled, with OpenCV as its reference).

Gymnasium's ``CarRacing`` draws every frame on a 1000x800 pygame surface (anti-aliased polygons,
one Python call per polygon), flips it, draws the indicator bar and smooth-scales the result to
96x96; that is ~97% of its step time. :class:`FrameRenderer` draws the same picture directly at
(a small multiple of) the output resolution:

* the scene (road tiles, kerbs, obstacles: any 4-vertex polygons) is given once per episode as one
  ``(M, 4, 2)`` array. Each frame the polygon centres go through one affine map, polygons outside
  the view are culled, the visible ones are transformed at once and drawn with one
  :func:`cv2.fillPoly` call per (layer, colour) group, in fixed-point (``shift``) coordinates;
* everything is drawn at ``supersample`` times the output size and reduced with
  ``cv2.INTER_AREA`` (a box filter, as pygame's ``smoothscale``);
* the indicator bar is composited at the output resolution with exact (analytic) pixel coverage.

Two rasterisers draw the same pixels. ``raster="opencv"`` makes the OpenCV calls named here
(about ten ``cv2.fillPoly``, a ``cv2.resize`` and the transforms per frame); it is the
reference. ``raster="compiled"`` (the default) does the whole view, from the culling to the 2x
downscale, in one Numba-compiled call (:mod:`bocurriculum.envs.raster`) on a one-byte canvas
of palette indices, reproducing ``cv2.fillPoly``'s rasterisation and ``cv2.transform``'s
arithmetic exactly; a frame with more than 256 colours falls back to OpenCV, and so does the
renderer on a machine where ``cv2.transform``'s arithmetic is neither of the two known ones
(probed once per process). ``tests/envs/test_raster.py`` compares them pixel for pixel.

A few details keep the picture faithful to stock:

* ``cv2.fillPoly`` fills the contours of one call by the even-odd rule (overlaps become holes),
  while Gymnasium paints later polygons over earlier ones. :meth:`FrameRenderer.set_scene`
  therefore gives each polygon a *layer*, one more than the highest layer of the earlier polygons
  it overlaps; polygons of one layer never overlap, so they can be grouped by colour freely, and
  layers are drawn in order.
* OpenCV rasterises "fat": a filled polygon also covers the pixels its outline touches, i.e. each
  edge lies ``0.5 * max(|nx|, |ny|)`` pixels (``n`` the unit normal) outside the true one.
  With ``edge_compensation`` polygons are shrunk by that amount on average over edge directions,
  minus pygame's own over-coverage (the vertex offsets are precomputed in world space per scene,
  so this costs one gather per frame); edges shared with a neighbouring scene polygon are shrunk
  by half of it only, so that neighbours still overlap by a hair and no grass shows through.
* The view is centred on the hull and turns with it, so after the first second stock draws the
  hull on the same pixels in every frame, with its vertices truncated to integers. The hull is
  composited after the downscale from a sprite rendered once at 8x, exactly there.
* pygame's ``smoothscale`` truncates: a flat area loses 2 levels at 96x96 (1 at 600x400);
  ``match_stock_levels`` applies the same loss.
* The score text (stock: pygame's default font, size 42) is drawn only when ``render`` gets a
  ``score``; each distinct string is rendered with pygame once and cached.

The view is Gymnasium ``CarRacing-v3``'s: the car sits at 1/2 of the width and 3/4 of the height
of a 1000x800 reference window, heading up, at ``ZOOM * SCALE`` pixels per metre after the first
second (zooming in from ``0.1 * SCALE`` during it); any output size is that window scaled (stock
``rgb_array`` is 600x400, ``state_pixels`` 96x96). Skid particles are not drawn (stock does not
draw them in ``state_pixels`` either, only in ``rgb_array``/``human``).

A renderer reuses internal buffers: use one per thread. ``benchmarks/bench_render.py`` prints its
speed and its difference to stock frames (docs/renderer-notes.md).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence

import cv2
import numpy as np

from bocurriculum.envs import raster as _raster
from bocurriculum.envs.car_physics import (
    angular_velocity,
    body_angle,
    joint_angle,
    linear_velocity,
    position,
    vec_x,
    vec_y,
)

__all__ = [
    "BG_COLOR",
    "GRASS_COLOR",
    "KERB_COLORS",
    "ROAD_COLOR",
    "FrameRenderer",
    "render_track_map",
    "tile_shade",
]

# Gymnasium CarRacing-v3 constants (gymnasium/envs/box2d/car_racing.py).
SCALE = 6.0
ZOOM = 2.7
PLAYFIELD = 2000 / SCALE
WINDOW_W, WINDOW_H = 1000, 800
BG_COLOR = (102, 204, 102)
GRASS_COLOR = (102, 230, 102)
ROAD_COLOR = (102, 102, 102)
KERB_COLORS = ((255, 255, 255), (255, 0, 0))  # kerb of an even / odd tile index
# car_dynamics.py
_SIZE = 0.02
_WHEEL_R = 27
_WHEEL_W = 14
_WHEEL_WHITE = (77, 77, 77)
_HULL_POLYS = (
    ((-60, 130), (60, 130), (60, 110), (-60, 110)),
    ((-15, 120), (15, 120), (20, 20), (-20, 20)),
    ((25, 20), (50, -10), (50, -40), (20, -90), (-20, -90), (-50, -40), (-50, -10), (-25, 20)),
    ((-50, -120), (50, -120), (50, -90), (-50, -90)),
)
# Outline of the union of the four hull polygons (one simple, non-convex polygon), so the hull is
# one fill and shrinking it opens no seams between its parts. (15.5, 110): where the edge
# (15, 120)-(20, 20) of the second polygon crosses y = 110.
_HULL_UNION = (
    (-60, 130), (60, 130), (60, 110), (15.5, 110), (20, 20), (25, 20), (50, -10), (50, -40),
    (20, -90), (50, -90), (50, -120), (-50, -120), (-50, -90), (-20, -90), (-50, -40),
    (-50, -10), (-25, 20), (-20, 20), (-15.5, 110), (-60, 110),
)  # fmt: skip

_SHIFT = 8  # fixed-point fractional bits for cv2.fillPoly
_PALETTE_RESET = 192  # colours the compiled rasteriser's palette keeps between frames
_NO_FIXED = np.zeros((0, 2), np.int32)
_NO_CALLS = np.zeros((0, 4), np.int64)


class _PaletteFull(Exception):
    """A frame needs more than 256 colours: the compiled rasteriser cannot draw it."""
_ONE = float(1 << _SHIFT)
_LINE = cv2.LINE_8


def tile_shade(road_color: Sequence[float], index: int) -> tuple[int, int, int]:
    """Colour stock gives road tile ``index`` (``road_color + 0.01 * (index % 3) * 255``,
    truncated), before a wheel touches it."""
    c = 0.01 * (index % 3) * 255
    return _as_color(np.asarray(road_color, dtype=np.float64) + c)


def _as_color(color) -> tuple[int, int, int]:
    c = np.asarray(color, dtype=np.float64).reshape(3)
    # Gymnasium converts with int() (truncation); colours may be float arrays like 104.55.
    return tuple(int(min(255.0, max(0.0, math.trunc(v)))) for v in c)


def _colors_u8(colors) -> np.ndarray:
    c = np.asarray(colors, dtype=np.float64)
    return np.clip(np.trunc(c), 0, 255).astype(np.uint8)


def _signed_area(p: np.ndarray) -> np.ndarray:
    """Signed area of polygons ``p`` (..., N, 2); positive when counter-clockwise (y up)."""
    x, y = p[..., 0], p[..., 1]
    return 0.5 * np.sum(x * np.roll(y, -1, axis=-1) - np.roll(x, -1, axis=-1) * y, axis=-1)


def _min_width(p: np.ndarray) -> np.ndarray:
    """Smallest extent of each polygon (K, N, 2) perpendicular to one of its edges."""
    e = np.roll(p, -1, axis=1) - p
    ln = np.sqrt((e**2).sum(-1))
    n = np.stack([-e[..., 1], e[..., 0]], -1) / np.maximum(ln, 1e-12)[..., None]
    proj = np.einsum("ked,kvd->kev", n, p)
    w = proj.max(-1) - proj.min(-1)
    w = np.where(ln > 1e-12, w, np.inf)
    return w.min(axis=1)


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
    # sweep along x: with the boxes sorted by their left side, a box can only overlap the
    # ones after it that start before it ends
    by_lo = np.argsort(lo[:, 0], kind="stable")
    end = np.searchsorted(lo[by_lo, 0], hi[by_lo, 0] - eps, side="left")
    pos = np.arange(m)
    count = np.maximum(end - pos - 1, 0)
    first = np.repeat(pos, count)
    second = np.arange(len(first)) - np.repeat(np.cumsum(count) - count, count) + first + 1
    i, j = by_lo[first], by_lo[second]
    i, j = np.minimum(i, j), np.maximum(i, j)
    ov = (
        (lo[i, 0] < hi[j, 0] - eps)
        & (lo[j, 0] < hi[i, 0] - eps)
        & (lo[i, 1] < hi[j, 1] - eps)
        & (lo[j, 1] < hi[i, 1] - eps)
    )
    cand = np.stack([i[ov], j[ov]], axis=1)
    if len(cand) == 0:
        return cand
    a = polys[cand[:, 0]]
    b = polys[cand[:, 1]]
    edges = np.concatenate([np.roll(a, -1, axis=1) - a, np.roll(b, -1, axis=1) - b], axis=1)
    axes = np.stack([-edges[..., 1], edges[..., 0]], axis=-1)  # (P, 8, 2), not normalised
    ln = np.sqrt((axes**2).sum(-1))
    pa = np.einsum("pkd,pvd->pkv", axes, a)
    pb = np.einsum("pkd,pvd->pkv", axes, b)
    tol = eps * ln
    separated = (pa.max(-1) <= pb.min(-1) + tol) | (pb.max(-1) <= pa.min(-1) + tol)
    separated &= ln > 0  # a zero-length edge gives no axis
    return cand[~separated.any(axis=1)]


def _layers(polys: np.ndarray, eps: float) -> np.ndarray:
    """Painter's layers: ``layer[j] = 1 + max(layer[i] for i < j overlapping j)``, else 0."""
    m = len(polys)
    layer = np.zeros(m, dtype=np.int64)
    pairs = _overlapping_pairs(polys, eps)
    if len(pairs) == 0:
        return layer
    pairs = np.ascontiguousarray(pairs[np.lexsort((pairs[:, 0], pairs[:, 1]))], np.int64)
    _raster.stack_layers(pairs, layer)
    return layer


def _shared_edges(polys: np.ndarray, eps: float) -> np.ndarray:
    """``(M, 4)`` bool: whether just outside the middle of each edge lies another polygon."""
    m = len(polys)
    shared = np.zeros((m, 4), dtype=bool)
    if m < 2:
        return shared
    area = _signed_area(polys)
    orient = np.where(area < 0, -1.0, 1.0)
    e = np.roll(polys, -1, axis=1) - polys
    ln = np.sqrt((e**2).sum(-1))
    outward = orient[:, None, None] * np.stack([e[..., 1], -e[..., 0]], -1)
    outward /= np.maximum(ln, 1e-12)[..., None]
    probes = (0.5 * (polys + np.roll(polys, -1, axis=1)) + outward * (10 * eps)).reshape(-1, 2)
    owner = np.repeat(np.arange(m), 4)
    lo = polys.min(axis=1) - eps
    hi = polys.max(axis=1) + eps
    # the boxes a probe may lie in: sorted by their left side, those starting at most one box
    # width (plus a margin) left of the probe and not right of it
    by_lo = np.argsort(lo[:, 0], kind="stable")
    left = lo[by_lo, 0]
    reach = float((hi[:, 0] - lo[:, 0]).max()) + 1.0 + 4 * eps
    a = np.searchsorted(left, probes[:, 0] - reach, side="left")
    b = np.searchsorted(left, probes[:, 0], side="right")
    count = np.maximum(b - a, 0)
    pi = np.repeat(np.arange(len(probes)), count)
    pj = by_lo[np.arange(len(pi)) - np.repeat(np.cumsum(count) - count, count)
               + np.repeat(a, count)]
    p = probes[pi]
    inside = (
        (p[:, 0] >= lo[pj, 0])
        & (p[:, 0] <= hi[pj, 0])
        & (p[:, 1] >= lo[pj, 1])
        & (p[:, 1] <= hi[pj, 1])
        & (owner[pi] != pj)
    )
    cand = np.stack([pi[inside], pj[inside]], 1)
    if len(cand) == 0:
        return shared
    pt = probes[cand[:, 0]]  # (C, 2)
    poly = polys[cand[:, 1]]  # (C, 4, 2)
    pe = e[cand[:, 1]]
    rel = pt[:, None, :] - poly
    cross = (pe[..., 0] * rel[..., 1] - pe[..., 1] * rel[..., 0]) * orient[cand[:, 1]][:, None]
    inside = (cross >= -eps * ln[cand[:, 1]]).all(axis=1)
    shared.reshape(-1)[cand[inside, 0]] = True
    return shared


def _stock_level_loss(width: int, height: int) -> int:
    """Levels pygame's ``smoothscale`` loses on a flat 1000x800 image scaled to
    ``width x height`` (fixed-point truncation; 2 at 96x96, 1 at 600x400); 0 without pygame."""
    try:
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        import pygame
    except ImportError:  # pragma: no cover - pygame comes with gymnasium[box2d]
        return 0
    surf = pygame.Surface((WINDOW_W, WINDOW_H))
    surf.fill((200, 200, 200))
    out = pygame.surfarray.array3d(pygame.transform.smoothscale(surf, (width, height)))
    return max(0, 200 - int(np.median(out)))


def _coverage(lo, hi, k: float, n: int) -> np.ndarray:
    """``(K, n)``: fraction of each of ``n`` output pixels covered by the stock-pixel-edge ranges
    ``[lo, hi)`` (stock pixel ``x`` spans ``[x, x + 1)``; output = stock * ``k``)."""
    lo = np.clip(np.asarray(lo, np.float64) * k, 0, n)
    hi = np.clip(np.asarray(hi, np.float64) * k, 0, n)
    j = np.arange(n, dtype=np.float64)
    return np.clip(np.minimum(j + 1, hi[:, None]) - np.maximum(j, lo[:, None]), 0.0, 1.0)


def _body_to_world(body, local: np.ndarray) -> np.ndarray:
    """Local vertices ``(N, 2)`` of a Box2D body -> world coordinates."""
    p = body.position
    a = body.angle
    c, s = math.cos(a), math.sin(a)
    x, y = local[:, 0], local[:, 1]
    return np.stack([p[0] + c * x - s * y, p[1] + s * x + c * y], -1)


def _miter_offsets(polys: np.ndarray, orient: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """Vertex displacements ``(K, N, 2)`` that move edge ``i`` (``p[i] -> p[i+1]``) of each
    polygon inwards by ``dist[:, i]`` (negative: outwards). Near-straight or very sharp corners
    get the mean of the two edge offsets instead of a miter."""
    e = np.roll(polys, -1, axis=1) - polys
    ln = np.maximum(np.sqrt((e**2).sum(-1)), 1e-12)
    # inward unit normal: left of the edge for a counter-clockwise polygon
    n = np.stack([-e[..., 1], e[..., 0]], -1) * (orient[:, None] / ln)[..., None]
    n = np.where((ln > 1e-9)[..., None], n, 0.0)
    na, da = np.roll(n, 1, axis=1), np.roll(dist, 1, axis=1)  # edge before the vertex
    nb, db = n, dist  # edge after it
    det = na[..., 0] * nb[..., 1] - na[..., 1] * nb[..., 0]
    ok = np.abs(det) > 0.3
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    u = np.stack(
        [(da * nb[..., 1] - db * na[..., 1]) * inv, (na[..., 0] * db - nb[..., 0] * da) * inv], -1
    )
    mean = 0.5 * (da[..., None] * na + db[..., None] * nb)
    return np.where(ok[..., None], u, mean)


class _Shrinkable:
    """World-space polygons with precomputed inward offsets: ``polys + U * s`` with
    ``s = min(1 / zoom, cap)`` is the polygon shrunk by the per-edge canvas amounts it was built
    with, never by more than a quarter of its width."""

    def __init__(self, polys: np.ndarray, dist_px: np.ndarray, px_per_m_at_zoom1: float):
        polys = np.asarray(polys, np.float64)
        orient = np.where(_signed_area(polys) < 0, -1.0, 1.0)
        self.polys = polys
        self.U = _miter_offsets(polys, orient, dist_px / px_per_m_at_zoom1)
        umax = np.sqrt((self.U**2).sum(-1)).max(axis=1)
        width = _min_width(polys) if len(polys) else np.zeros(0)
        self.cap = np.where(umax > 0, 0.25 * width / np.maximum(umax, 1e-300), np.inf)
        self._zoom = None
        self._cached = None

    def at(self, zoom: float, idx=None) -> np.ndarray:
        """The polygons shrunk for ``zoom`` (all, or those at ``idx``)."""
        if self._zoom != zoom:
            s = np.minimum(1.0 / zoom, self.cap)
            self._cached = self.polys + self.U * s[:, None, None]
            self._zoom = zoom
        return self._cached if idx is None else self._cached.take(idx, axis=0)


_ARITHMETIC: list = []


def _transform_arithmetic() -> bool | None:
    """How ``cv2.transform`` maps points on this machine: ``True`` with a fused multiply-add
    (OpenCV's AVX2 code), ``False`` without, ``None`` if neither reproduces it (then the
    renderer keeps OpenCV). Probed once per process on random points and matrices."""
    if not _ARITHMETIC:
        rng = np.random.default_rng(0)
        found = None
        for fused in (True, False):
            ok = True
            for n in (1, 2, 3, 5, 8, 17, 64, 301):
                pts = rng.uniform(-400, 400, (n, 2))
                m = rng.uniform(-60, 60, (2, 3))
                ref = cv2.transform(pts.reshape(-1, 1, 2), m).reshape(-1, 2)
                got = np.empty_like(pts)
                _raster.transform_points(pts, m, fused, got)
                ok = ok and bool(np.array_equal(got, ref))
            if ok:
                found = fused
                break
        _ARITHMETIC.append(found)
    return _ARITHMETIC[0]


class FrameRenderer:
    """Draws CarRacing's car-centred view from precomputed world-space polygons.

    Args:
        width, height: output size in pixels (96x96 = stock ``state_pixels``, 600x400 = stock
            ``rgb_array``). The view is the stock 1000x800 window scaled to this size.
        supersample: polygons are drawn at ``supersample`` times the output size, then
            box-filtered down (``cv2.INTER_AREA``). 2 is the default: 1 is only ~15% faster
            but twice as far from stock (aliased edges); 3 and 4 are closer to stock but ~1.7x
            slower (OpenCV has a fast path for exactly 2x; 4 is done as two 2x steps). See
            docs/renderer-notes.md.
        bg_color, grass_color: playfield colour and colour of the lighter grass patches.
        zoom, scale: Gymnasium's ``ZOOM`` and ``SCALE``; after the first second the view shows
            ``zoom * scale`` reference-window pixels per metre.
        playfield: half-size of the square playfield (outside it is black).
        edge_compensation: undo OpenCV's over-coverage of polygon edges (see module docstring).
        match_stock_levels: lose the levels pygame's ``smoothscale`` loses to truncation.
    """

    #: pygame's own over-coverage, in reference-window pixels: it truncates vertices to
    #: integers and fills inclusively, so a polygon covers about half a pixel beyond each edge.
    #: Fitted against CarRacing-v3 frames (docs/renderer-notes.md).
    stock_overcoverage = 0.5
    #: mean of ``max(|nx|, |ny|)`` over edge directions (OpenCV's over-coverage is half of it)
    _MEAN_DIAMOND = 2 * math.sqrt(2) / math.pi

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
        raster: str = "compiled",
    ) -> None:
        if int(width) < 1 or int(height) < 1 or int(supersample) < 1:
            raise ValueError("width, height and supersample must be positive")
        if raster not in ("compiled", "opencv"):
            raise ValueError(f"raster must be 'compiled' or 'opencv', got {raster!r}")
        self.raster = raster
        self._compiled = raster == "compiled"
        self.width = int(width)
        self.height = int(height)
        self.supersample = int(supersample)
        self.zoom = float(zoom)
        self.scale = float(scale)
        self.playfield = float(playfield)
        self.edge_compensation = bool(edge_compensation)
        self._cw = self.width * self.supersample
        self._ch = self.height * self.supersample
        self._kx = self._cw / WINDOW_W  # reference-window pixel -> canvas pixel
        self._ky = self._ch / WINDOW_H
        self._kiso = math.sqrt(self._kx * self._ky)
        self._kmax = max(self._kx, self._ky)
        self._canvas = np.zeros((self._ch, self._cw, 3), dtype=np.uint8)
        self._bg_template = np.empty_like(self._canvas)
        # the compiled rasteriser draws palette indices (one byte a pixel) instead of colours
        self._index = np.zeros((self._ch, self._cw), dtype=np.uint8)
        self._palette = np.zeros((256, 3), dtype=np.uint8)
        self._palette_ids: dict = {}
        self._group_ids = None  # palette index of each (layer, colour) group of the scene
        self._car_ids = None  # (car geometry, palette index of each wheel)
        self._frame_ids = np.zeros(_raster.N_I, np.int64)
        self._frame_f = np.zeros(_raster.N_F)
        # the compiled path maps points as cv2.transform does here, or is not used
        self._fused = _transform_arithmetic() if self._compiled else None
        if self._fused is None:
            self._compiled = False
        self.set_background(bg_color, grass_color)
        self._level_loss = _stock_level_loss(self.width, self.height) if match_stock_levels else 0
        # canvas pixels by which free edges are shrunk (OpenCV over-coverage minus pygame's)
        self._shrink_free = 0.5 * self._MEAN_DIAMOND - self.stock_overcoverage * 0.5 * (
            self._kx + self._ky
        )
        self._shrink_shared = 0.25 * self._MEAN_DIAMOND
        if not self.edge_compensation:
            self._shrink_free = self._shrink_shared = 0.0
        self._init_grass()
        f = self._frame_f  # draw_view's constant parameters
        f[_raster.F_VIEW_RADIUS] = self._view_radius
        f[_raster.F_PLAYFIELD] = self.playfield
        f[_raster.F_GRASS_DIM] = self._grass_dim
        f[_raster.F_WHEEL_R] = _WHEEL_R * _SIZE
        f[_raster.F_CULL_X] = 0.5 * self._cw - 0.5
        self._frame_ids[_raster.I_FUSED] = bool(self._fused)
        # what NumPy's float -> int32 cast gives out of range here (x86: INT_MIN)
        with np.errstate(invalid="ignore"):
            big = np.array([3e9, -3e9, np.nan]).astype(np.int32).tolist()
        self._frame_ids[_raster.I_CAST_HIGH : _raster.I_CAST_NAN + 1] = big
        self._frame_ids[_raster.I_DOWNSCALE] = self.supersample == 2
        self._init_indicators()
        self._font = None
        self._car_cache = None
        self._hull_color_src = None
        self._hull_color = (204, 0, 0)
        self._sprites: dict = {}
        self._centre_offsets: dict = {}  # canvas rows -> offset of their centre (_visible)
        self._sprite = None
        self._steady_zoom = self.zoom * self.scale
        self.set_scene(np.zeros((0, 4, 2)), np.zeros((0, 3), dtype=np.uint8))

    # ------------------------------------------------------------------ scene
    def set_background(self, bg_color: Sequence[int], grass_color: Sequence[int]) -> None:
        """Set the playfield and grass-patch colours (stock ``domain_randomize`` varies them)."""
        self.bg_color = _as_color(bg_color)
        self.grass_color = _as_color(grass_color)
        self._car_ids = None  # the compiled path's palette indices of these colours
        self._bg_template[...] = np.array(self.bg_color, np.uint8)

    def set_scene(self, polygons: np.ndarray, colors: np.ndarray) -> None:
        """Set the polygons drawn over the grass, in drawing order (later ones on top).

        Args:
            polygons: ``(M, 4, 2)`` world coordinates (road tiles, kerbs, obstacles...).
            colors: ``(M, 3)`` RGB, uint8 or anything convertible (floats are truncated, as
                Gymnasium's ``int(c)``).
        """
        polys = np.asarray(polygons, dtype=np.float64)
        if polys.size == 0:
            polys = polys.reshape(0, 4, 2)
        if polys.ndim != 3 or polys.shape[1:] != (4, 2):
            raise ValueError(f"polygons must have shape (M, 4, 2), got {polys.shape}")
        cols = np.asarray(colors)
        if cols.size == 0:
            cols = cols.reshape(0, 3)
        if cols.shape != (len(polys), 3):
            raise ValueError(f"colors must have shape ({len(polys)}, 3), got {cols.shape}")
        if not np.isfinite(polys).all():
            raise ValueError("polygons must be finite")
        m = len(polys)
        self._polys = polys.copy()
        self._colors = _colors_u8(cols)
        extent = max(1.0, float(np.abs(polys).max())) if m else 1.0
        self._layer = _layers(polys, 1e-9 * extent)
        # an edge against another polygon is shrunk by half as much, so neighbours keep
        # overlapping by a hair and no background shows through the seam
        shared = _shared_edges(polys, 1e-6 * extent)
        dist = np.where(shared, self._shrink_shared, self._shrink_free)
        self._scene = _Shrinkable(polys, dist, self._kiso)
        centres = polys.mean(axis=1)
        self._centres = np.ascontiguousarray(centres.reshape(-1, 1, 2))
        self._centres2 = self._centres.reshape(-1, 2)
        radii = np.sqrt(((polys - centres[:, None]) ** 2).sum(-1)).max(axis=1)
        self._radii = radii.reshape(-1, 1, 1)
        self._lim_key = None
        cols = self._colors.astype(np.int64)
        self._key = (self._layer << 24) | (cols[:, 0] << 16) | (cols[:, 1] << 8) | cols[:, 2]
        self._regroup()

    def set_color(self, index: int, color) -> None:
        """Recolour polygon ``index`` (stock repaints a road tile when a wheel first touches it)."""
        c = _as_color(color)
        if tuple(self._colors[index].tolist()) != c:
            self._colors[index] = c
            self._key[index] = (int(self._layer[index]) << 24) | (c[0] << 16) | (c[1] << 8) | c[2]
            self._dirty = True

    @property
    def colors(self) -> np.ndarray:
        """The current ``(M, 3)`` uint8 colours (a read-only view)."""
        v = self._colors.view()
        v.flags.writeable = False
        return v

    @property
    def num_layers(self) -> int:
        """Number of painter's layers of the scene (see module docstring)."""
        return int(self._layer.max()) + 1 if len(self._layer) else 0

    def _regroup(self) -> None:
        """Order of the polygons by (layer, colour) and where each group starts in it."""
        key = self._key
        m = len(key)
        order = np.empty(m, np.int64)
        rank = np.empty(m, np.int64)
        starts = np.empty(m, np.int64)
        g = _raster.sort_groups(key, order, rank, starts)
        self._order, self._rank, self._group_starts = order, rank, starts[:g]
        self._group_colors = [
            ((k >> 16) & 255, (k >> 8) & 255, k & 255) for k in key[order[starts[:g]]].tolist()
        ]
        self._group_ids = None
        self._dirty = False

    # -------------------------------------------------------------- geometry
    def zoom_at(self, t: float) -> float:
        """Reference-window pixels per metre at time ``t`` (stock's first-second zoom-in)."""
        t = min(max(float(t), 0.0), 1.0)
        return 0.1 * self.scale * (1.0 - t) + self.zoom * self.scale * t

    def view_transform(self, x: float, y: float, angle: float, t: float) -> np.ndarray:
        """``(2, 3)`` affine map from world to output pixel coordinates (pixel centres at
        integers) for a car at ``(x, y)`` with heading ``angle`` at time ``t``."""
        M, _ = self._transform(x, y, angle, t, 1.0 / self.supersample)
        return M

    def _transform(self, x: float, y: float, angle: float, t: float, k: float = 1.0):
        (a00, a01, bx), (a10, a11, by), z = self._transform_terms(x, y, angle, t, k)
        return np.array([[a00, a01, bx], [a10, a11, by]]), z

    def _transform_terms(self, x: float, y: float, angle: float, t: float, k: float = 1.0):
        """The view transform's rows (Python floats) and the zoom, see ``_transform``."""
        z = self.zoom_at(t)
        c, s = math.cos(angle), math.sin(angle)
        kx, ky = self._kx * k, self._ky * k
        # stock: screen = z R(-angle) (p - pos) + (W/2, H/4), then the surface is flipped
        # vertically. pygame truncates vertex coordinates and fills inclusively, so they act as
        # pixel-edge coordinates: canvas pixel centre = edge * k - 0.5.
        a00, a01 = kx * z * c, kx * z * s
        a10, a11 = ky * z * s, -ky * z * c
        bx = kx * (WINDOW_W / 2) - 0.5 - (a00 * x + a01 * y)
        by = ky * (WINDOW_H * 3 / 4) - 0.5 - (a10 * x + a11 * y)
        return (a00, a01, bx), (a10, a11, by), z

    def _visible(self, centres: np.ndarray, lim: np.ndarray, M: np.ndarray, rows: int):
        """Sorted indices of the polygons whose centre ``(K, 1, 2)`` lies within ``lim``
        ``(K, 1, 2)`` of the centre of the canvas' first ``rows`` rows."""
        off = self._centre_offsets.get(rows)
        if off is None:
            off = self._centre_offsets[rows] = np.array(
                [[0.0, 0.0, 0.5 * self._cw - 0.5], [0.0, 0.0, 0.5 * rows - 0.5]])
        c = cv2.transform(centres, M - off)
        np.abs(c, out=c)
        inside = c <= lim  # (K, 1, 2) bool; both coordinates inside <=> the uint16 is 0x0101
        return np.flatnonzero(inside.view(np.uint16).ravel() == 0x0101)

    def _scene_lim(self, z: float, rows: int) -> np.ndarray:
        if self._lim_key != (z, rows):
            half = np.array([0.5 * self._cw, 0.5 * rows])
            self._lim = half + (self._radii * (z * self._kmax) + 2.0)
            self._lim_key = (z, rows)
        return self._lim

    @staticmethod
    def _fixed(world: np.ndarray, M1: np.ndarray) -> np.ndarray:
        """World polygons ``(K, N, 2)`` -> fixed-point canvas coordinates (``M1``: the view
        transform scaled by ``2**shift``; truncation biases by 1/512 pixel at most)."""
        k, n = world.shape[:2]
        return cv2.transform(world.reshape(-1, 1, 2), M1).astype(np.int32).reshape(k, n, 2)

    # ---------------------------------------------------------------- render
    def render(
        self, car, t: float, indicators: bool = True, score: float | None = None
    ) -> np.ndarray:
        """Render the car-centred view.

        Args:
            car: a ``gymnasium.envs.box2d.car_dynamics.Car`` (or anything with ``hull`` and
                ``wheels`` Box2D bodies shaped like it).
            t: seconds since reset (drives the zoom-in of the first second).
            indicators: draw the black indicator bar (speed, ABS, steering, angular velocity).
            score: if given (and ``indicators``), draw it in the bar as stock does
                (``f"{score:04.0f}"``, white on black, bottom left). Stock shows the episode
                return before the current step's -0.1.

        Returns:
            ``(height, width, 3)`` uint8 RGB, a new array.
        """
        if self._dirty:
            self._regroup()
        hull = car.hull
        pos = position(hull)  # hull.position, hull.angle (see envs.car_physics)
        x, y = vec_x(pos), vec_y(pos)
        angle = body_angle(hull)
        # the indicator bar covers whole output rows: leave them out of the drawing
        rows = self._bar_row0 if indicators and self._bar_exact else self.height
        out = None
        self._sprite = None
        if self._compiled and math.isfinite(x + y + angle):  # else OpenCV's path says why
            try:
                out = self._draw_compiled(car, x, y, angle, t, rows)
            except _PaletteFull:  # more than 256 colours in one frame: draw it with OpenCV
                self._reset_palette()
        if out is None:
            M, z = self._transform(x, y, angle, t)
            M1 = M * _ONE
            canvas = self._canvas[: rows * self.supersample]
            self._draw_background(canvas, x, y, angle, M1, z)
            self._draw_scene(canvas, M, M1, z)
            self._draw_car(canvas, car, M1, z)
            out = self._downsample(canvas, rows)
        if self._sprite is not None:
            r0, r1, c0, c1, inv, alpha, color = self._sprite
            sub = out[r0:r1, c0:c1]
            sub[...] = cv2.blendLinear(sub, color, inv, alpha)
        leveled = indicators and self._draw_indicators(out, car, score)
        if self._level_loss and not leveled:
            cv2.subtract(out, (self._level_loss,) * 3 + (0,), dst=out)
        return out

    def _draw_compiled(self, car, x, y, angle, t, rows: int) -> np.ndarray:
        """The view (background, scene, car) drawn by one compiled call on the palette canvas
        and box-filtered into a new output image (its first ``rows`` rows); the same pixels
        as the OpenCV path (``_draw_background``, ``_draw_scene``, ``_draw_car``)."""
        if len(self._palette_ids) > _PALETTE_RESET:
            self._reset_palette()  # start the palette afresh (between frames only)
        index = self._index[: rows * self.supersample]
        crows = len(index)
        if self._group_ids is None:
            self._group_ids = np.array([self._color_id(c) for c in self._group_colors], np.int64)
        row0, row1, z = self._transform_terms(x, y, angle, t)
        geo = self._car_geometry(car, z)
        wheels = car.wheels
        poses = []
        for w in wheels:
            p = position(w)
            poses.append((vec_x(p), vec_y(p), body_angle(w), w.phase))
        hull_pts = self._hull_pts(car, geo, lambda: np.array([row0, row1]) * _ONE, z)
        hull, hull_calls = self._hull_calls(geo, hull_pts) if hull_pts else (_NO_FIXED, _NO_CALLS)
        ids = self._frame_ids
        if self._car_ids is None or self._car_ids[0] is not geo:
            wheel_ids = np.array([self._color_id(c) for c in geo["wheel_colors"]], np.int64)
            ids[_raster.I_BACKGROUND] = self._color_id(self.bg_color)
            ids[_raster.I_BLACK] = self._color_id((0, 0, 0))
            ids[_raster.I_GRASS] = self._color_id(self.grass_color)
            ids[_raster.I_WHITE] = self._color_id(_WHEEL_WHITE)
            ids[_raster.I_WHEELS_ONE_CALL] = geo["same_color"]
            self._car_ids = (geo, wheel_ids)  # only once all of them are in the palette
        f = self._frame_f
        f[_raster.F_CAR_X] = x
        f[_raster.F_CAR_Y] = y
        f[_raster.F_ANGLE] = angle
        f[_raster.F_ZOOM] = z
        f[_raster.F_STRIPE_X] = geo["stripe_x"]
        f[_raster.F_STRIPE_D] = geo["stripe_d"]
        f[_raster.F_M : _raster.F_M + 6] = (*row0, *row1)
        f[_raster.F_CULL_Y] = 0.5 * crows - 0.5
        out = np.empty((self.height, self.width, 3), np.uint8)
        _raster.draw_view(
            index, out[:rows], f, ids, self._field.at(z)[0], self._grass_at(z),
            self._scene.at(z), self._order, self._centres2, self._scene_lim(z, crows)[:, 0],
            self._group_starts, self._group_ids,
            np.array(poses, np.float64).reshape(len(wheels), 4), geo["wheel_local"],
            self._car_ids[1], hull, hull_calls, self._palette,
        )
        if self.supersample == 2:
            return out
        if self.supersample == 1:
            _raster.expand_palette(index, self._palette, out[:rows])
            return out
        rgb = self._canvas[:crows]
        _raster.expand_palette(index, self._palette, rgb)
        return self._downsample(rgb, rows)

    def _hull_calls(self, geo: dict, hull_pts: list) -> tuple:
        """The hull's fixed-point polygons as one point array and its fill calls (cached with
        them)."""
        hid = self._color_id(self._hull_color)
        cached = geo.get("hull_calls")
        if cached is None or cached[0] is not hull_pts or cached[1] != hid:
            pts = np.concatenate([h.reshape(-1, 2) for h in hull_pts])
            calls, start = [], 0
            for h in hull_pts:
                calls.append((start, 1, h.shape[1], hid))
                start += h.shape[1]
            cached = geo["hull_calls"] = (hull_pts, hid, pts, np.array(calls, np.int64))
        return cached[2], cached[3]

    def _reset_palette(self) -> None:
        """Forget the palette and every index taken from it."""
        self._palette_ids.clear()
        self._group_ids = None
        self._car_ids = None

    def _color_id(self, color: tuple) -> int:
        """Palette index of ``color`` (a new one if needed)."""
        ids = self._palette_ids
        i = ids.get(color)
        if i is None:
            i = len(ids)
            if i >= 256:
                raise _PaletteFull
            ids[color] = i
            self._palette[i] = color
        return i

    def _downsample(self, canvas: np.ndarray, rows: int) -> np.ndarray:
        """The output image: ``canvas`` box-filtered into its first ``rows`` rows."""
        ss = self.supersample
        out = np.empty((self.height, self.width, 3), np.uint8)
        top = out[:rows]
        if ss == 1:
            np.copyto(top, canvas)
        elif ss == 2:
            cv2.resize(canvas, (self.width, rows), dst=top, interpolation=cv2.INTER_AREA)
        elif ss & (ss - 1) == 0:  # other powers of two: repeated 2x (OpenCV's fast path)
            img = canvas
            while ss > 1:
                h, w = img.shape[:2]
                img = cv2.resize(img, (w // 2, h // 2), interpolation=cv2.INTER_AREA)
                ss //= 2
            np.copyto(top, img)
        else:
            cv2.resize(canvas, (self.width, rows), dst=top, interpolation=cv2.INTER_AREA)
        return out

    def _init_grass(self) -> None:
        g = self.playfield / 20.0
        self._grass_dim = g
        xs, ys = np.meshgrid(np.arange(-20, 20, 2), np.arange(-20, 20, 2), indexing="ij")
        x0 = g * xs
        y0 = g * ys
        grass = np.stack(
            [
                np.stack([x0 + g, y0], -1),
                np.stack([x0, y0], -1),
                np.stack([x0, y0 + g], -1),
                np.stack([x0 + g, y0 + g], -1),
            ],
            axis=2,
        )  # (20, 20, 4, 2): patch [ix, iy] covers x in g*(2ix-20) + [0, g], same for y
        flat = grass.reshape(-1, 4, 2)
        self._grass = _Shrinkable(flat, np.full((len(flat), 4), self._shrink_free), self._kiso)
        self._grass_n = grass.shape[0]
        self._grass_zoom = None
        f = self.playfield
        field = np.array([[[f, f], [f, -f], [-f, -f], [-f, f]]])
        self._field = _Shrinkable(field, np.full((1, 4), self._shrink_free), self._kiso)
        # half-diagonal of the view, in reference-window pixels
        self._view_radius = math.hypot(WINDOW_W / 2, WINDOW_H / 2) + 2.0

    def _background_plan(self, car_x, car_y, angle, z) -> tuple:
        """``(inside, (ix0, ix1, iy0, iy1))``: whether the view lies inside the playfield
        (else it is drawn on black), and the grass patches whose cell meets its bounding box
        (an empty range when ``ix1 < ix0`` or ``iy1 < iy0``)."""
        # world point at the view centre: reference-window (500, 400), i.e. 200 px ahead of the
        # car; the view lies within view_radius / z of it
        r = self._view_radius / z
        cx = car_x - math.sin(angle) * (WINDOW_H / 4) / z
        cy = car_y + math.cos(angle) * (WINDOW_H / 4) / z
        inside = max(abs(cx), abs(cy)) + r <= self.playfield
        g = self._grass_dim
        n = self._grass_n
        ix0 = max(0, math.ceil(((cx - r) / g - 1 + 20) / 2))
        ix1 = min(n - 1, math.floor(((cx + r) / g + 20) / 2))
        iy0 = max(0, math.ceil(((cy - r) / g - 1 + 20) / 2))
        iy1 = min(n - 1, math.floor(((cy + r) / g + 20) / 2))
        return inside, (ix0, ix1, iy0, iy1)

    def _grass_at(self, z: float) -> np.ndarray:
        """The ``(n, n, 4, 2)`` grid of grass patches shrunk for ``z``."""
        if self._grass_zoom != z:
            n = self._grass_n
            self._grass_grid = self._grass.at(z).reshape(n, n, 4, 2)
            self._grass_zoom = z
        return self._grass_grid

    def _draw_background(self, canvas, car_x, car_y, angle, M1, z) -> None:
        inside, (ix0, ix1, iy0, iy1) = self._background_plan(car_x, car_y, angle, z)
        if inside:
            np.copyto(canvas, self._bg_template[: len(canvas)])
        else:
            canvas.fill(0)
            self._fill(canvas, self._fixed(self._field.at(z), M1), self.bg_color)
        if ix1 < ix0 or iy1 < iy0:
            return
        block = self._grass_at(z)[ix0 : ix1 + 1, iy0 : iy1 + 1].reshape(-1, 4, 2)
        self._fill(canvas, self._fixed(block, M1), self.grass_color)

    @staticmethod
    def _fill(canvas: np.ndarray, pts: np.ndarray, color: tuple) -> None:
        cv2.fillPoly(canvas, pts, color, _LINE, _SHIFT)

    def _draw_scene(self, canvas, M, M1, z) -> None:
        if len(self._key) == 0:
            return
        rows = len(canvas)
        idx = self._visible(self._centres, self._scene_lim(z, rows), M, rows)
        if len(idx) == 0:
            return
        # visible polygons in (layer, colour) order, and where each group starts among them
        rank = np.sort(self._rank[idx])
        pts = self._fixed(self._scene.at(z, self._order[rank]), M1)
        cuts = np.searchsorted(rank, self._group_starts).tolist()
        cuts.append(len(idx))
        colors = self._group_colors
        for g in range(len(colors)):
            s, e = cuts[g], cuts[g + 1]
            if e > s:
                self._fill(canvas, pts[s:e], colors[g])

    # ------------------------------------------------------------------- car
    def _car_geometry(self, car, z: float) -> dict:
        cache = self._car_cache
        if cache is not None and cache[0] is car and cache[1] == z:
            return cache[2]
        if cache is not None and cache[0] is car:
            base = cache[3]
        else:
            wheel = np.array(car.wheels[0].fixtures[0].shape.vertices, dtype=np.float64)
            hull = [np.array(f.shape.vertices, dtype=np.float64) for f in car.hull.fixtures]
            stock = len(hull) == len(_HULL_POLYS) and all(
                len(h) == len(p)
                and np.allclose(
                    np.sort(h / _SIZE, axis=0), np.sort(np.array(p, float), axis=0), atol=1e-3
                )
                for h, p in zip(hull, _HULL_POLYS)
            )
            d = self._shrink_free
            # the stock hull is drawn as the outline of its union (shrinking separate,
            # overlapping fixtures would open seams between them); any other hull as its
            # fixtures, unshrunk
            hulls = [np.array(_HULL_UNION, dtype=np.float64) * _SIZE] if stock else hull
            base = {
                "wheel": _Shrinkable(wheel[None], np.full((1, len(wheel)), d), self._kiso),
                "hull": [
                    _Shrinkable(h[None], np.full((1, len(h)), d if stock else 0.0), self._kiso)
                    for h in hulls
                ],
                "half_width": float(np.abs(wheel[:, 0]).max()),
                "hull_fixtures": hull if stock else None,
                "wheel_colors": [_as_color(np.asarray(w.color, float) * 255) for w in car.wheels],
            }
        hulls = [h.at(z)[0] for h in base["hull"]]
        wheel = base["wheel"].at(z)[0]
        d_m = min(self._shrink_free / (self._kiso * z), 0.25 * base["half_width"])
        colors = base["wheel_colors"]
        geo = {
            "hull_fixtures": base["hull_fixtures"],
            "hull_local": hulls,
            "wheel_local": np.ascontiguousarray(wheel, dtype=np.float64),
            "stripe_x": _WHEEL_W * _SIZE - d_m,
            "stripe_d": d_m,
            "same_color": all(c == colors[0] for c in colors),
            "wheel_colors": colors,
        }
        self._car_cache = (car, z, geo, base)
        return geo

    def _car_world(self, car, geo: dict) -> tuple:
        """World vertices ``(P, 2)`` of the wheels (``n_wheel`` first, in wheel order) and of
        the white bands of the tyres that show one (``n_stripe``, quads), as stock draws them:
        ``(world, n_wheel, n_stripe)``. Each vertex is ``p + R(angle) v`` written out in
        floats (as ``raster.car_world`` does; a C compiler could fuse a complex product's
        multiply-adds)."""
        wheels = car.wheels
        local = geo["wheel_local"].tolist()
        verts = []
        stripes = []
        sx = geo["stripe_x"]
        sd = geo["stripe_d"]
        wr = _WHEEL_R * _SIZE
        cos, sin = math.cos, math.sin
        for w in wheels:
            p = position(w)
            a = body_angle(w)
            px, py = vec_x(p), vec_y(p)
            ca, sa = cos(a), sin(a)
            verts += [(px + (ca * vx - sa * vy), py + (ca * vy + sa * vx)) for vx, vy in local]
            # the white band of the rotating tyre (stock Car.draw)
            ph = w.phase
            s1, s2 = sin(ph), sin(ph + 1.2)
            if s1 > 0 and s2 > 0:
                continue
            c1 = math.copysign(1.0, cos(ph)) if s1 > 0 else cos(ph)
            c2 = math.copysign(1.0, cos(ph + 1.2)) if s2 > 0 else cos(ph + 1.2)
            ya, yb = (wr * c1, wr * c2) if c1 <= c2 else (wr * c2, wr * c1)
            dy = min(sd, 0.25 * (yb - ya))
            ya += dy
            yb -= dy
            stripes += [
                (px + (ca * vx - sa * vy), py + (ca * vy + sa * vx))
                for vx, vy in ((-sx, ya), (sx, ya), (sx, yb), (-sx, yb))
            ]
        n_wheel = len(verts)
        verts += stripes
        world = np.array(verts, dtype=np.float64).reshape(-1, 2)
        return world, n_wheel, len(stripes)

    def _hull_pts(self, car, geo: dict, make_m1, z) -> list:
        """The hull's fixed-point polygons to fill, or ``[]`` when it is composited from a
        sprite after the downscale (``self._sprite``). ``make_m1()`` gives the fixed-point
        view transform (needed once per zoom)."""
        hull = car.hull
        hc = hull.color
        if hc is not self._hull_color_src:
            self._hull_color = _as_color(np.asarray(hc, float) * 255)
            self._hull_color_src = hc
        if geo["hull_fixtures"] is not None and z == self._steady_zoom:
            # stock hull, zoom settled: drawn after the downscale from an exact sprite (the
            # same one every frame while the hull keeps its colour)
            cached = geo.get("sprite")
            if cached is None or cached[0] != self._hull_color:
                cached = geo["sprite"] = (
                    self._hull_color, self._hull_sprite(geo["hull_fixtures"], z))
            self._sprite = cached[1]
            return []
        # the view is centred on the hull and turns with it: for a given zoom the hull always
        # lands on the same canvas pixels, so transform it once
        hull_pts = geo.get("hull_pts")
        if hull_pts is None:
            M1 = make_m1()
            hull_pts = geo["hull_pts"] = [
                self._fixed(_body_to_world(hull, h)[None], M1) for h in geo["hull_local"]
            ]
        return hull_pts

    def _draw_car(self, canvas, car, M1, z) -> None:
        geo = self._car_geometry(car, z)
        world, n_wheel, n_stripe = self._car_world(car, geo)
        pts = cv2.transform(world.reshape(-1, 1, 2), M1).astype(np.int32).reshape(-1, 2)
        nw = len(car.wheels)
        wpts = pts[:n_wheel].reshape(nw, -1, 2)
        if geo["same_color"]:
            self._fill(canvas, wpts, geo["wheel_colors"][0])
        else:
            for i in range(nw):
                self._fill(canvas, wpts[i : i + 1], geo["wheel_colors"][i])
        if n_stripe:
            self._fill(canvas, pts[n_wheel:].reshape(-1, 4, 2), _WHEEL_WHITE)
        for p in self._hull_pts(car, geo, lambda: M1, z):
            self._fill(canvas, p, self._hull_color)

    def _hull_sprite(self, hulls: list, z: float) -> tuple:
        """``(r0, r1, c0, c1, 1 - alpha, colour image)`` of the hull at the output resolution.

        The view is centred on the hull and turns with it, so stock draws the hull on the same
        pixels in every frame (after the first second): vertex ``v`` (car coordinates, metres)
        at reference pixel ``(W/2 + z vx, H/4 + z vy)`` before the flip, truncated to integers,
        and pygame fills the pixels whose centres are inside. That shape is rendered once here at
        8x the output resolution and box-filtered, instead of at ``supersample``x every frame."""
        key = (z, self._hull_color, tuple(h.tobytes() for h in hulls))
        sprite = self._sprites.get(key)
        if sprite is not None:
            return sprite
        S = 8
        polys = []
        for local in hulls:
            ref = np.trunc(np.array([WINDOW_W / 2, WINDOW_H / 4]) + z * local) + 0.5
            # output pixel-edge coordinates of the pixel centres, then S-times canvas centres
            polys.append(np.stack([ref[:, 0] * self._sx, (WINDOW_H - ref[:, 1]) * self._sy], -1))
        allp = np.concatenate(polys)
        c0 = max(0, math.floor(allp[:, 0].min()) - 1)
        c1 = min(self.width, math.ceil(allp[:, 0].max()) + 1)
        r0 = max(0, math.floor(allp[:, 1].min()) - 1)
        r1 = min(self.height, math.ceil(allp[:, 1].max()) + 1)
        mask = np.zeros(((r1 - r0) * S, (c1 - c0) * S), np.uint8)
        pygame_fat = self.stock_overcoverage * S * 0.5 * (self._sx + self._sy)
        for p in polys:
            q = (p - np.array([c0, r0])) * S - 0.5
            orient = np.where(_signed_area(q[None]) < 0, -1.0, 1.0)
            e = np.roll(q, -1, axis=0) - q
            n = np.abs(e) / np.maximum(np.sqrt((e**2).sum(-1)), 1e-12)[:, None]
            d = 0.5 * n.max(axis=1) - pygame_fat  # negative: grows by pygame's over-coverage
            q = q + _miter_offsets(q[None], orient, d[None])[0]
            cv2.fillPoly(mask, (q[None] * _ONE).astype(np.int32), 255, _LINE, _SHIFT)
        alpha = cv2.resize(mask, (c1 - c0, r1 - r0), interpolation=cv2.INTER_AREA)
        alpha = alpha.astype(np.float32) / 255.0
        color = np.empty((r1 - r0, c1 - c0, 3), np.uint8)
        color[...] = np.array(self._hull_color, np.uint8)
        sprite = (r0, r1, c0, c1, 1.0 - alpha, alpha, color)
        if len(self._sprites) > 16:
            self._sprites.clear()
        self._sprites[key] = sprite
        return sprite

    # ------------------------------------------------------------ indicators
    def _init_indicators(self) -> None:
        W, H = self.width, self.height
        self._sx = W / WINDOW_W  # reference-window pixel edge -> output pixel edge
        self._sy = H / WINDOW_H
        s = WINDOW_W / 40.0
        h = WINDOW_H / 40.0
        # the black bar covers reference rows [700, 800)
        self._bar_top = WINDOW_H - 5 * h
        bar = _coverage([self._bar_top], [WINDOW_H], self._sy, H)[0]
        r0 = int(np.flatnonzero(bar)[0])
        self._bar_row0 = r0
        self._bar_keep = (1.0 - bar[r0:])[:, None, None]  # what is left of the view there
        self._bar_exact = bool(np.all(bar[r0:] == 1.0))
        # cumulative coverage: output rows (from the bar's top) / columns covered by reference
        # pixel edges [a, b) are table[b] - table[a]
        crow = _coverage(np.zeros(WINDOW_H + 1), np.arange(WINDOW_H + 1), self._sy, H)[:, r0:]
        ccol = _coverage(np.zeros(WINDOW_W + 1), np.arange(WINDOW_W + 1), self._sx, W)
        self._crow, self._ccol = crow, ccol
        base = int(WINDOW_H - h)  # 780: the bottom of the vertical bars
        # vertical bars at places 5 (speed), 7..10 (wheel omegas): pygame fills the columns
        # place*s .. (place+1)*s inclusive, i.e. pixel edges [floor(place*s), floor(..)+1),
        # and the rows from an integer top (bottom, for a negative value) to row 780. Their
        # paint is separable: row coverage (a table over the possible tops and bottoms) times
        # column coverage (fixed). Row table index: top - 700 for rows [top, 781), top in
        # 700..780; bottom - 700 for rows [780, bottom), bottom in 781..800; 101: not drawn.
        tops = np.arange(int(self._bar_top), base + 1)
        bots = np.arange(base + 1, WINDOW_H + 1)
        rows = np.concatenate([crow[base + 1] - crow[tops], crow[bots] - crow[base]])
        self._vrows = np.concatenate([rows, np.zeros((1, rows.shape[1]))])  # (102, rows)
        self._vbars = []
        cols = []
        for p, k, color in (
            (5, 0.02, (255, 255, 255)),
            (7, 0.01, (0, 0, 255)),
            (8, 0.01, (0, 0, 255)),
            (9, 0.01, (51, 0, 255)),
            (10, 0.01, (51, 0, 255)),
        ):
            x0, x1 = math.floor(p * s), math.floor((p + 1) * s) + 1
            self._vbars.append((x0, x1, k, color))
            cols.append((ccol[x1] - ccol[x0])[:, None] * np.array(color, np.float64))
        # The wheel bars 7..10 touch: each one's last pixel column is also the next one's first,
        # which stock paints over where the next bar reaches. So bars 7, 8, 9 own that column
        # only in the rows the next bar leaves free (an extra "rectangle" each).
        extra = []
        for i in (1, 2, 3):
            x1, color = self._vbars[i][1], self._vbars[i][3]
            shared = (ccol[x1] - ccol[x1 - 1])[:, None] * np.array(color, np.float64)
            cols[i] = cols[i] - shared
            extra.append(shared)
        cols = np.array(cols + extra)  # (8, W, 3)
        used = np.flatnonzero(cols.sum(axis=(0, 2)))
        self._vblock = (int(used[0]), int(used[-1]) + 1)
        self._vcols = np.ascontiguousarray(
            cols[:, self._vblock[0] : self._vblock[1]].reshape(len(cols), -1)
        )  # (8, block width * 3)
        self._vbase = base
        # horizontal bars (steering at place 20, angular velocity at 30): rows H-4h .. H-2h;
        # full columns come from a template, the two end columns from a table of 257 coverages
        ya, yb = math.floor(WINDOW_H - 4 * h), math.floor(WINDOW_H - 2 * h) + 1
        self._hrows = (ya, yb)
        hr = crow[yb] - crow[ya]
        hs = np.flatnonzero(hr)
        self._hr0, self._hr1 = r0 + int(hs[0]), r0 + int(hs[-1]) + 1
        prof = hr[hs[0] : hs[-1] + 1]
        frac = np.arange(257) / 256.0
        self._hbars = []
        for color in ((0, 255, 0), (255, 0, 0)):
            col = prof[:, None] * np.array(color, np.float64)  # (rows, 3)
            full = np.ascontiguousarray(
                np.broadcast_to(np.rint(col).astype(np.uint8)[:, None, :], (len(prof), W, 3))
            )
            ends = np.rint(frac[:, None, None, None] * col[None, :, None, :]).astype(np.uint8)
            self._hbars.append((color, full, ends))  # ends: (257, rows, 1, 3)
        self._text: dict = {}  # score text patches
        # the vertical bars' paint is a function of their 5 row indices: kept per index tuple
        # (while the speed and the wheels' spin change little between frames, it repeats)
        self._vpaint: dict = {}

    def _indicator_rects(self, car) -> list:
        """Stock's indicator rectangles ``(x0, x1, y0, y1, color)``, in reference pixel edges
        (pygame truncates the corners and fills inclusively), in drawing order."""
        h = WINDOW_H / 40.0
        s = WINDOW_W / 40.0
        hull = car.hull
        wheels = car.wheels
        v = hull.linearVelocity
        speed = math.sqrt(v[0] * v[0] + v[1] * v[1])
        vals = (speed, wheels[0].omega, wheels[1].omega, wheels[2].omega, wheels[3].omega)
        rects = []
        floor = math.floor
        base = self._vbase
        for val, (x0, x1, k, color, *_) in zip(vals, self._vbars):
            if val > 1e-4:  # stock's render_if_min
                y0 = floor(WINDOW_H - (h + h * k * val))
                rects.append((x0, x1, max(y0, 0), base + 1, color))
            elif val < -1e-4:
                y1 = floor(WINDOW_H - (h + h * k * val)) + 1
                rects.append((x0, x1, base, min(y1, WINDOW_H), color))
        y0, y1 = self._hrows
        for val, place, k, (color, *_) in zip(
            (wheels[0].joint.angle, hull.angularVelocity), (20, 30), (-10.0, -0.8), self._hbars
        ):
            if abs(val) > 1e-4:
                xa, xb = place * s, (place + k * val) * s
                if xb < xa:
                    xa, xb = xb, xa
                x0 = min(max(floor(xa), 0), WINDOW_W)
                x1 = min(max(floor(xb) + 1, 0), WINDOW_W)
                rects.append((x0, x1, y0, y1, color))
        return rects

    def _draw_indicators(self, out: np.ndarray, car, score) -> bool:
        """Draw the indicator bar (and the score); ``True`` if the stock level loss was applied
        to the whole image too (the compiled path does it in the same call)."""
        hull = car.hull
        wheels = car.wheels
        idx = self._vertical_rows(car)
        if self._compiled and self._bar_exact and idx is not None:
            # the bar's writes compiled, and the level loss with them when no score follows
            loss = self._level_loss if score is None else 0
            (_, full0, ends0), (_, full1, ends1) = self._hbars
            _raster.indicator_bars(
                out, self._bar_row0, self._vertical_block(idx), self._vblock[0],
                joint_angle(wheels[0].joint), angular_velocity(hull), self._hr0, self._hr1,
                self._sx, full0, ends0, full1, ends1, loss)
            if score is not None:
                self._draw_score(out, score)
            return loss > 0
        s = WINDOW_W / 40.0
        floor = math.floor
        top = self._bar_row0
        if self._bar_exact:
            out[top:] = 0
        else:
            out[top:] = np.rint(out[top:] * self._bar_keep).astype(np.uint8)
        if idx is None:  # a bar reaches above the black bar (speed above ~200)
            self._draw_indicators_slow(out, self._indicator_rects(car))
        else:
            b0, b1 = self._vblock
            if self._bar_exact:
                out[top:, b0:b1] = self._vertical_block(idx)
            else:  # the top row keeps part of the view
                paint = self._vertical_paint(idx)
                paint += out[top:, b0:b1].reshape(paint.shape)
                out[top:, b0:b1] = cv2.convertScaleAbs(paint).reshape(-1, b1 - b0, 3)
            # horizontal bars: full columns from a template, end columns by coverage
            sx = self._sx
            r0, r1 = self._hr0, self._hr1
            W = self.width
            for val, place, k, (_, full, ends) in zip(
                (joint_angle(wheels[0].joint), angular_velocity(hull)),
                (20, 30),
                (-10.0, -0.8),
                self._hbars,
            ):
                if abs(val) > 1e-4:
                    xa, xb = place * s, (place + k * val) * s
                    if xb < xa:
                        xa, xb = xb, xa
                    u0 = min(max(floor(xa), 0), WINDOW_W) * sx
                    u1 = min(max(floor(xb) + 1, 0), WINDOW_W) * sx
                    cl, cr = floor(u0), min(math.ceil(u1), W) - 1
                    if cr < cl:
                        continue
                    if cl == cr:
                        out[r0:r1, cl : cl + 1] = ends[round((u1 - u0) * 256)]
                        continue
                    out[r0:r1, cl : cl + 1] = ends[round((cl + 1 - u0) * 256)]
                    out[r0:r1, cr : cr + 1] = ends[round((u1 - cr) * 256)]
                    if cr > cl + 1:
                        out[r0:r1, cl + 1 : cr] = full[:, cl + 1 : cr]
        if score is not None:
            self._draw_score(out, score)
        return False

    def _vertical_rows(self, car) -> list | None:
        """The row indices of the five vertical bars (speed, wheel spins) into ``_vrows``, or
        ``None`` if one reaches above the black bar."""
        h = WINDOW_H / 40.0
        wheels = car.wheels
        v = linear_velocity(car.hull)  # hull.linearVelocity
        vx, vy = vec_x(v), vec_y(v)
        speed = math.sqrt(vx * vx + vy * vy)
        floor = math.floor
        idx = []
        for val, (_, _, k, _) in zip(
            (speed, wheels[0].omega, wheels[1].omega, wheels[2].omega, wheels[3].omega),
            self._vbars,
        ):
            if val > 1e-4:  # stock's render_if_min
                i = floor(WINDOW_H - (h + h * k * val)) - 700
                if i < 0:
                    return None
                idx.append(i)
            elif val < -1e-4:
                bottom = min(floor(WINDOW_H - (h + h * k * val)) + 1, WINDOW_H)
                idx.append(bottom - 700)
            else:
                idx.append(101)
        return idx

    def _vertical_block(self, idx: list) -> np.ndarray:
        """The vertical bars' uint8 paint for row indices ``idx`` (bar covering whole rows),
        kept per index tuple: while the speed and the wheels' spin change little, it repeats."""
        key = tuple(idx)
        block = self._vpaint.get(key)
        if block is None:
            if len(self._vpaint) >= 4096:
                self._vpaint.clear()
            b0, b1 = self._vblock
            block = self._vpaint[key] = cv2.convertScaleAbs(
                self._vertical_paint(idx)).reshape(-1, b1 - b0, 3)
        return block

    def _vertical_paint(self, idx: list) -> np.ndarray:
        """``(bar rows, block width * 3)`` float paint of the vertical bars for their row
        indices ``idx`` (see ``_init_indicators``)."""
        rows = self._vrows[idx]  # (5, rows)
        free = np.maximum(rows[1:4] - rows[2:5], 0.0)  # rows the next wheel bar leaves
        return np.concatenate([rows, free]).T @ self._vcols

    def _draw_indicators_slow(self, out: np.ndarray, rects: list) -> None:
        """General case (a bar reaching above the black bar, at speeds above ~200): the
        rectangles' exact coverage, added up (they are all but disjoint), over the picture."""
        H, W = self.height, self.width
        f = out.astype(np.float64)
        f[self._bar_row0 :] *= self._bar_keep
        cover = np.zeros((H, W))
        paint = np.zeros((H, W, 3))
        for x0, x1, y0, y1, color in rects:
            a = np.outer(
                _coverage([y0], [y1], self._sy, H)[0], _coverage([x0], [x1], self._sx, W)[0]
            )
            cover += a
            paint += a[..., None] * np.array(color, np.float64)
        f = f * np.clip(1.0 - cover, 0.0, 1.0)[..., None] + paint
        np.clip(f, 0, 255, out=f)
        out[:] = np.rint(f).astype(np.uint8)

    # ----------------------------------------------------------------- score
    def _draw_score(self, out: np.ndarray, score: float) -> None:
        text = f"{score:04.0f}"
        patch = self._text.get(text)
        if patch is None:
            if len(self._text) > 4096:
                self._text.clear()
            patch = self._render_text(text)
            self._text[text] = patch
        r0, r1, c0, c1, p = patch
        if p is not None:
            # white glyphs in an opaque black box, on the black bar (away from the bars): add
            sub = out[r0:r1, c0:c1]
            cv2.add(sub, p, dst=sub)

    def _render_text(self, text: str):
        """Stock draws the score with pygame's default font, size 42, white on black, centred at
        (60, 750) of the 1000x800 window. Render it once per distinct string and box-filter it
        to the output size: ``(r0, r1, c0, c1, uint8 patch)``; the patch is None without
        pygame."""
        try:
            os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
            import pygame
        except ImportError:  # pragma: no cover
            return (0, 0, 0, 0, None)
        if self._font is None:
            pygame.font.init()
            self._font = pygame.font.Font(pygame.font.get_default_font(), 42)
        surf = self._font.render(text, True, (255, 255, 255), (0, 0, 0))
        tw, th = surf.get_size()
        x0 = 60 - tw // 2  # pygame's Rect.center
        y0 = int(WINDOW_H - WINDOW_H * 2.5 / 40.0) - th // 2
        grey = pygame.surfarray.array_red(surf).T.astype(np.float64)  # (th, tw)
        xs = np.arange(tw, dtype=np.float64) + x0
        ys = np.arange(th, dtype=np.float64) + y0
        wx = _coverage(xs, xs + 1, self._sx, self.width)  # (tw, W)
        wy = _coverage(ys, ys + 1, self._sy, self.height)  # (th, H)
        cs = np.flatnonzero(wx.sum(0))
        rs = np.flatnonzero(wy.sum(0))
        if len(cs) == 0 or len(rs) == 0:
            return (0, 0, 0, 0, None)
        c0, c1, r0, r1 = cs[0], cs[-1] + 1, rs[0], rs[-1] + 1
        g = wy[:, r0:r1].T @ grey @ wx[:, c0:c1]
        patch = np.repeat(np.rint(np.clip(g, 0, 255)).astype(np.uint8)[..., None], 3, axis=2)
        return int(r0), int(r1), int(c0), int(c1), patch


def render_track_map(
    polygons: np.ndarray,
    colors: np.ndarray,
    size: tuple[int, int] = (800, 800),
    *,
    extent: float | None = None,
    center: tuple[float, float] = (0.0, 0.0),
    bg_color: Sequence[int] = BG_COLOR,
    grass_color: Sequence[int] = GRASS_COLOR,
    grass: bool = True,
    supersample: int = 3,
    playfield: float = PLAYFIELD,
) -> np.ndarray:
    """Top-down map of the playfield (grass, road, kerbs, obstacles), world +y up.

    Args:
        polygons, colors: as :meth:`FrameRenderer.set_scene` (drawn in order, later on top).
        size: ``(width, height)`` of the image in pixels.
        extent: half-size of the square world region shown along the shorter image side
            (default: the whole playfield).
        center: world point at the image centre.
        grass: draw the lighter grass patches.
        supersample: anti-aliasing factor.

    Returns:
        ``(height, width, 3)`` uint8 RGB.
    """
    width, height = int(size[0]), int(size[1])
    ss = max(1, int(supersample))
    ext = float(extent if extent is not None else playfield)
    cw, ch = width * ss, height * ss
    k = min(cw, ch) / (2 * ext)
    A = np.array([[k, 0.0], [0.0, -k]])
    b = np.array([cw / 2 - 0.5 - k * center[0], ch / 2 - 0.5 + k * center[1]])
    canvas = np.zeros((ch, cw, 3), np.uint8)

    def fixed(p):
        q = np.asarray(p, np.float64) @ A.T + b
        return np.rint(q * _ONE).astype(np.int32)

    f = playfield
    field = [[[f, f], [f, -f], [-f, -f], [-f, f]]]
    cv2.fillPoly(canvas, fixed(field), _as_color(bg_color), _LINE, _SHIFT)
    if grass:
        g = playfield / 20.0
        sq = [
            [(g * x + g, g * y), (g * x, g * y), (g * x, g * y + g), (g * x + g, g * y + g)]
            for x in range(-20, 20, 2)
            for y in range(-20, 20, 2)
        ]
        cv2.fillPoly(canvas, fixed(sq), _as_color(grass_color), _LINE, _SHIFT)
    polys = np.asarray(polygons, np.float64).reshape(-1, 4, 2)
    cols = _colors_u8(colors).reshape(-1, 3).astype(np.int64)
    if len(polys):
        layer = _layers(polys, 1e-9 * max(1.0, float(np.abs(polys).max())))
        key = (layer << 24) | (cols[:, 0] << 16) | (cols[:, 1] << 8) | cols[:, 2]
        order = np.argsort(key, kind="stable")
        pts = fixed(polys[order])
        ks = key[order]
        cuts = (np.flatnonzero(ks[1:] != ks[:-1]) + 1).tolist()
        for s, e in zip([0, *cuts], [*cuts, len(ks)]):
            kk = int(ks[s])
            color = ((kk >> 16) & 255, (kk >> 8) & 255, kk & 255)
            cv2.fillPoly(canvas, pts[s:e], color, _LINE, _SHIFT)
    if ss > 1:
        canvas = cv2.resize(canvas, (width, height), interpolation=cv2.INTER_AREA)
    return canvas
