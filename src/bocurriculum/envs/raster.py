"""The pixel env's frame in compiled code: polygon fills that reproduce ``cv2.fillPoly`` pixel
for pixel, ``cv2.transform``'s arithmetic, the 2x box-filter downscale and the indicator bar,
for :class:`bocurriculum.envs.render.FrameRenderer` (its ``raster="compiled"``).

The renderer used to make about ten ``cv2.fillPoly`` calls, a ``cv2.resize`` and several
``cv2.transform`` calls per frame, with NumPy glue between them; with the bindings' overhead
that was most of a pixel env step. Here one call (:func:`draw_view`) culls the scene, maps the
polygons, fills them on a one-channel canvas of *palette indices* (one byte a pixel instead of
three) and box-filters the result straight into the RGB output.

The fill is ``cv2.fillPoly`` with ``LINE_8`` and a fractional ``shift`` as OpenCV 4.11 and later
do it (the project requires 4.11; 4.10's differs at the image border and at fractional
vertices), written from its documented and observed behaviour (``tests/envs/test_raster.py``
compares the two on thousands of random polygons, on, around and far off the canvas):

* vertices are fixed point: ``x`` is kept with 16 fractional bits, ``y`` is rounded to a pixel
  row (half up);
* every edge of every contour is first drawn as an 8-connected Bresenham line between its
  rounded end points, clipped to the image (Cohen-Sutherland with truncating integer
  intersections, then stepping from the left end); this makes the fill "fat";
* an edge whose outline was clipped enters the fill as the clipped outline does: its clipped
  (pixel) end points, extended back to the edge's own top row (so that fill and outline agree
  at the image border); other edges keep their fractional end points;
* then the rows are filled by the even-odd rule over all contours of the call: on row ``y`` the
  edges with ``y0 <= y < y1`` cross at ``x = x_top + (y - y0) * dx`` (``dx`` the truncated
  per-row slope), sorted and paired, and each pair fills the pixels from ``ceil(xa)`` to
  ``floor(xb)``.

Points are mapped as ``cv2.transform`` maps them on this machine: ``fma(m00, x, m01 y) + m02``
where OpenCV's code uses fused multiply-adds (its AVX2 build does), ``m00 x + m01 y + m02``
otherwise; the renderer probes which once per process (``_fma`` is LLVM's exactly rounded
``fma``). The downscale is ``cv2.resize(..., INTER_AREA)`` at exactly half the size: each output
value is ``(a + b + c + d + 2) >> 2`` of its 2x2 block.
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba.core import types
from numba.extending import intrinsic

from bocurriculum.envs.kernels import _compiled

__all__ = [
    "car_world", "downscale_palette", "draw_calls", "draw_view", "expand_palette",
    "indicator_bars", "sort_groups", "stack_layers", "transform_points",
]

_XY_SHIFT = 16
_XY_ONE = 1 << _XY_SHIFT


@intrinsic
def _fma(typingctx, a, b, c):
    """``a * b + c`` rounded once (LLVM's ``fma``: the CPU's instruction, or the C library's
    exact software version where the CPU has none)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        d = ir.DoubleType()
        fn = builder.module.declare_intrinsic("llvm.fma", [d], ir.FunctionType(d, [d, d, d]))
        return builder.call(fn, args)

    return sig, codegen


@_compiled()
def _affine(m, fused, x, y):
    # cv2.transform's arithmetic for one point: with FMA (OpenCV's AVX2 code) or without
    if fused:
        return (_fma(m[0, 0], x, m[0, 1] * y) + m[0, 2],
                _fma(m[1, 0], x, m[1, 1] * y) + m[1, 2])
    return (m[0, 0] * x + m[0, 1] * y + m[0, 2],
            m[1, 0] * x + m[1, 1] * y + m[1, 2])


@_compiled("void(float64[:, ::1], float64[:, ::1], boolean, float64[:, ::1])")
def transform_points(pts, m, fused, out):
    """``out = cv2.transform(pts[:, None], m)[:, 0]`` for ``(P, 2)`` points and a ``(2, 3)``
    matrix, with (``fused``) or without a fused multiply-add."""
    for i in range(pts.shape[0]):
        out[i, 0], out[i, 1] = _affine(m, fused, pts[i, 0], pts[i, 1])


@_compiled()
def _to_int32(u, cast):
    # NumPy's astype(int32): truncation in range; out of range and NaN what ``cast`` says
    # (too large, too small, NaN; measured from NumPy on this machine)
    if math.isnan(u):
        return np.int32(cast[2])
    if u >= 2147483648.0:
        return np.int32(cast[0])
    if u <= -2147483649.0:
        return np.int32(cast[1])
    return np.int32(np.int64(u))


@_compiled()
def _put_fixed(buf, j, m, fused, x, y, cast):
    # one vertex, transformed and truncated to int32 as the OpenCV path does
    u, v = _affine(m, fused, x, y)
    buf[j, 0] = _to_int32(u, cast)
    buf[j, 1] = _to_int32(v, cast)


@_compiled()
def _clip_line(w, h, x1, y1, x2, y2):
    # Cohen-Sutherland with integer (truncating) intersections, as OpenCV's clipLine
    right = w - 1
    bottom = h - 1
    c1 = (x1 < 0) + (x1 > right) * 2 + (y1 < 0) * 4 + (y1 > bottom) * 8
    c2 = (x2 < 0) + (x2 > right) * 2 + (y2 < 0) * 4 + (y2 > bottom) * 8
    if (c1 & c2) == 0 and (c1 | c2) != 0:
        if c1 & 12:
            a = 0 if c1 < 8 else bottom
            x1 += _tdiv((a - y1) * (x2 - x1), y2 - y1)
            y1 = a
            c1 = (x1 < 0) + (x1 > right) * 2
        if c2 & 12:
            a = 0 if c2 < 8 else bottom
            x2 += _tdiv((a - y2) * (x2 - x1), y2 - y1)
            y2 = a
            c2 = (x2 < 0) + (x2 > right) * 2
        if (c1 & c2) == 0 and (c1 | c2) != 0:
            if c1:
                a = 0 if c1 == 1 else right
                y1 += _tdiv((a - x1) * (y2 - y1), x2 - x1)
                x1 = a
                c1 = 0
            if c2:
                a = 0 if c2 == 1 else right
                y2 += _tdiv((a - x2) * (y2 - y1), x2 - x1)
                x2 = a
                c2 = 0
    return (c1 | c2) == 0, x1, y1, x2, y2


@_compiled()
def _tdiv(a, b):
    # C's integer division (truncation toward zero); Python's // floors
    q = abs(a) // abs(b)
    return q if (a >= 0) == (b >= 0) else -q


@_compiled()
def _line(img, x1, y1, x2, y2, v):
    h, w = img.shape
    if not (0 <= x1 < w and 0 <= x2 < w and 0 <= y1 < h and 0 <= y2 < h):
        ok, x1, y1, x2, y2 = _clip_line(w, h, x1, y1, x2, y2)
        if not ok:
            return
    if x2 < x1:  # step from the left end
        x1, y1, x2, y2 = x2, y2, x1, y1
    dx = x2 - x1
    dy = y2 - y1
    sy = 1
    if dy < 0:
        dy = -dy
        sy = -1
    x = x1
    y = y1
    if dy > dx:  # steep: a step in y each pixel, in x when the error turns negative
        err = dy - 2 * dx
        for _ in range(dy + 1):
            img[y, x] = v
            if err < 0:
                err += 2 * dy - 2 * dx
                x += 1
            else:
                err -= 2 * dx
            y += sy
    else:
        err = dx - 2 * dy
        for _ in range(dx + 1):
            img[y, x] = v
            if err < 0:
                err += 2 * dx - 2 * dy
                y += sy
            else:
                err -= 2 * dy
            x += 1


@_compiled()
def _edge_scratch(n):
    # _fill_call's work array for calls of up to n vertices
    return np.empty((8, max(n, 1)), np.int64)


@_compiled()
def _fill_call(img, pts, start, k, n, v, scratch):
    """One ``cv2.fillPoly(img, pts[start:start + k * n].reshape(k, n, 2), v, LINE_8, 8)``;
    ``scratch``: an ``(8, >= k * n)`` int64 work array (:func:`_edge_scratch`)."""
    ey0, ey1, ex, edx = scratch[0], scratch[1], scratch[2], scratch[3]  # the edges
    order, ax, adx, ay1 = scratch[4], scratch[5], scratch[6], scratch[7]  # the active ones
    h, w = img.shape
    if h == 0 or w == 0:
        return
    ne = 0
    for c in range(k):
        base = start + c * n
        px0 = np.int64(pts[base + n - 1, 0]) << 8
        py0 = (np.int64(pts[base + n - 1, 1]) + 128) >> 8
        for i in range(n):
            px1 = np.int64(pts[base + i, 0]) << 8
            py1 = (np.int64(pts[base + i, 1]) + 128) >> 8
            tx0 = (px0 + (_XY_ONE >> 1)) >> _XY_SHIFT
            tx1 = (px1 + (_XY_ONE >> 1)) >> _XY_SHIFT
            _line(img, tx0, py0, tx1, py1, v)
            if py0 != py1:
                # the edge as the fill sees it: where the outline was clipped, the clipped
                # (pixel) end points, extended back to the edge's own rows
                cx0, cy0, cx1, cy1 = px0, py0, px1, py1
                if not (0 <= tx0 < w and 0 <= tx1 < w and 0 <= py0 < h and 0 <= py1 < h):
                    _, ux0, uy0, ux1, uy1 = _clip_line(w, h, tx0, py0, tx1, py1)
                    if uy0 != uy1:
                        cy0 = uy0
                        cy1 = uy1
                    cx0 = ux0 << _XY_SHIFT
                    cx1 = ux1 << _XY_SHIFT
                d = _tdiv(cx1 - cx0, cy1 - cy0)
                if py0 < py1:
                    ey0[ne] = py0
                    ey1[ne] = py1
                    ex[ne] = cx0 + (py0 - cy0) * d
                else:
                    ey0[ne] = py1
                    ey1[ne] = py0
                    ex[ne] = cx1 + (py1 - cy1) * d
                edx[ne] = d
                ne += 1
            px0 = px1
            py0 = py1
    if ne < 2:
        return
    # edges by their top row (their order within a row does not matter: the spans of a row
    # depend on the set of crossings only)
    for i in range(ne):
        order[i] = i
    for i in range(1, ne):
        j = i
        o = order[i]
        while j > 0 and ey0[order[j - 1]] > ey0[o]:
            order[j] = order[j - 1]
            j -= 1
        order[j] = o
    ymax = 0
    for i in range(ne):
        ymax = max(ymax, ey1[i])
    ymax = min(ymax, h)
    y = max(ey0[order[0]], 0)
    na = 0  # active edges, kept sorted by x
    nxt = 0
    while y < ymax:
        # drop the edges that end above this row
        m = 0
        for i in range(na):
            if ay1[i] > y:
                ax[m] = ax[i]
                adx[m] = adx[i]
                ay1[m] = ay1[i]
                m += 1
        na = m
        # add the edges that start on (or, for the first row, above) it
        while nxt < ne and ey0[order[nxt]] <= y:
            e = order[nxt]
            nxt += 1
            if ey1[e] <= y:
                continue
            ax[na] = ex[e] + (y - ey0[e]) * edx[e]
            adx[na] = edx[e]
            ay1[na] = ey1[e]
            na += 1
        if na == 0:
            if nxt >= ne:
                break
            y = ey0[order[nxt]]
            continue
        # insertion sort by x (the list is nearly sorted from the row before)
        for i in range(1, na):
            xi = ax[i]
            di = adx[i]
            yi = ay1[i]
            j = i
            while j > 0 and ax[j - 1] > xi:
                ax[j] = ax[j - 1]
                adx[j] = adx[j - 1]
                ay1[j] = ay1[j - 1]
                j -= 1
            ax[j] = xi
            adx[j] = di
            ay1[j] = yi
        for i in range(0, na - 1, 2):
            x1 = (ax[i] + _XY_ONE - 1) >> _XY_SHIFT
            x2 = ax[i + 1] >> _XY_SHIFT
            if x1 < w and x2 >= 0:
                x1 = max(x1, 0)
                x2 = min(x2, w - 1)
                img[y, x1 : x2 + 1] = v
        for i in range(na):
            ax[i] += adx[i]
        y += 1


_IMG = "uint8[:, ::1]"
_PTS = "int32[:, ::1]"
_CALLS = "int64[:, ::1]"
_RGB = "uint8[:, :, ::1]"


@_compiled()  # compiled on first use (tests and the OpenCV comparison; the renderer uses draw_view)
def draw_calls(img, pts, calls):
    """Draw fill calls on the one-channel ``img`` (rows, width) uint8, in order.

    Args:
        img: C-contiguous ``(rows, width)`` uint8, drawn in place.
        pts: ``(P, 2)`` int32 vertices, fixed point with 8 fractional bits (``shift=8``).
        calls: ``(G, 4)`` int64 rows ``(start, contours, vertices per contour, value)``: call
            ``g`` is ``cv2.fillPoly(img, pts[start:start + k * n].reshape(k, n, 2), value,
            cv2.LINE_8, 8)``.
    """
    cap = 0
    for g in range(calls.shape[0]):
        cap = max(cap, calls[g, 1] * calls[g, 2])
    scratch = _edge_scratch(cap)
    for g in range(calls.shape[0]):
        _fill_call(img, pts, calls[g, 0], calls[g, 1], calls[g, 2], np.uint8(calls[g, 3]),
                   scratch)


@_compiled(f"void({_IMG}, {_IMG}, {_RGB})")
def downscale_palette(img, palette, out):
    """``out[r, c] = (sum of palette[img[2r:2r+2, 2c:2c+2]] + 2) >> 2`` per channel: the
    palette image's colours box-filtered to half size (``cv2.INTER_AREA`` at 2x).

    Args:
        img: ``(2 * rows, 2 * width)`` uint8 palette indices.
        palette: ``(256, 3)`` uint8 colours.
        out: ``(rows, width, 3)`` uint8, written.
    """
    # each colour packed into one integer, a channel every 10 bits: four of them and the
    # rounding term add up without carries (4 * 255 + 2 < 1024)
    packed = np.empty(256, np.uint32)
    for i in range(256):
        packed[i] = (np.uint32(palette[i, 0]) | (np.uint32(palette[i, 1]) << 10)
                     | (np.uint32(palette[i, 2]) << 20))
    half = np.uint32(2 | (2 << 10) | (2 << 20))
    rows, width = out.shape[0], out.shape[1]
    for r in range(rows):
        a = img[2 * r]
        b = img[2 * r + 1]
        o = out[r]
        for c in range(width):
            t = (packed[a[2 * c]] + packed[a[2 * c + 1]] + packed[b[2 * c]]
                 + packed[b[2 * c + 1]] + half)
            o[c, 0] = np.uint8((t >> 2) & 255)
            o[c, 1] = np.uint8((t >> 12) & 255)
            o[c, 2] = np.uint8((t >> 22) & 255)


@_compiled(f"void({_IMG}, {_IMG}, {_RGB})")
def expand_palette(img, palette, out):
    """``out[...] = palette[img]``: the palette image's colours (``out``: ``img``'s shape
    by 3)."""
    for r in range(img.shape[0]):
        a = img[r]
        o = out[r]
        for c in range(img.shape[1]):
            p = a[c]
            o[c, 0] = palette[p, 0]
            o[c, 1] = palette[p, 1]
            o[c, 2] = palette[p, 2]


@_compiled("int64(float64[:, ::1], float64[:, ::1], float64, float64, float64, float64[:, ::1])")
def car_world(wheels, local, stripe_x, stripe_d, wheel_r, out):
    """World vertices of the wheels and of their tyres' white bands, as
    ``FrameRenderer._car_world`` computes them (its Python complex arithmetic, written out).

    Args:
        wheels: ``(W, 4)`` rows ``(x, y, angle, phase)`` of the wheel bodies.
        local: ``(V, 2)`` wheel polygon in wheel coordinates.
        stripe_x, stripe_d: the band's half width and its shrink; ``wheel_r``: wheel radius.
        out: ``(W * V + 4 * W, 2)``: the wheels' vertices, then 4 per band shown.

    Returns:
        The number of band vertices written after the ``W * V`` wheel vertices.
    """
    nv = local.shape[0]
    j = wheels.shape[0] * nv
    for w in range(wheels.shape[0]):
        px, py, a, ph = wheels[w, 0], wheels[w, 1], wheels[w, 2], wheels[w, 3]
        ca = math.cos(a)
        sa = math.sin(a)
        for i in range(nv):
            vx, vy = local[i, 0], local[i, 1]
            out[w * nv + i, 0] = px + (ca * vx - sa * vy)
            out[w * nv + i, 1] = py + (ca * vy + sa * vx)
        s1 = math.sin(ph)
        s2 = math.sin(ph + 1.2)
        if s1 > 0 and s2 > 0:
            continue
        c1 = math.copysign(1.0, math.cos(ph)) if s1 > 0 else math.cos(ph)
        c2 = math.copysign(1.0, math.cos(ph + 1.2)) if s2 > 0 else math.cos(ph + 1.2)
        if c1 <= c2:
            ya, yb = wheel_r * c1, wheel_r * c2
        else:
            ya, yb = wheel_r * c2, wheel_r * c1
        q = 0.25 * (yb - ya)
        dy = min(stripe_d, q)  # Python's min(stripe_d, q)
        ya += dy
        yb -= dy
        for vx, vy in ((-stripe_x, ya), (stripe_x, ya), (stripe_x, yb), (-stripe_x, yb)):
            out[j, 0] = px + (ca * vx - sa * vy)
            out[j, 1] = py + (ca * vy + sa * vx)
            j += 1
    return j - wheels.shape[0] * nv


#: ``draw_view``'s scalar parameters: indices into its ``f`` (float) and ``i`` (int) arrays
F_CAR_X, F_CAR_Y, F_ANGLE, F_ZOOM, F_VIEW_RADIUS, F_PLAYFIELD, F_GRASS_DIM = range(7)
F_STRIPE_X, F_STRIPE_D, F_WHEEL_R = range(7, 10)
F_M = 10  # the view transform's 6 terms, row by row, from here
F_CULL_X, F_CULL_Y = 16, 17  # the canvas centre the culling measures from
N_F = 18
I_FUSED, I_DOWNSCALE, I_BACKGROUND, I_BLACK, I_GRASS, I_WHITE = range(6)
I_WHEELS_ONE_CALL = 6  # all wheels one colour: one fill call (else one per wheel)
I_CAST_HIGH, I_CAST_LOW, I_CAST_NAN = 7, 8, 9  # NumPy's int32 of too large, too small, NaN
N_I = 10


@_compiled()
def _background_plan(f):
    # FrameRenderer._background_plan, the same float operations
    z = f[F_ZOOM]
    r = f[F_VIEW_RADIUS] / z
    cx = f[F_CAR_X] - math.sin(f[F_ANGLE]) * 200.0 / z  # WINDOW_H / 4
    cy = f[F_CAR_Y] + math.cos(f[F_ANGLE]) * 200.0 / z
    ax, ay = abs(cx), abs(cy)
    inside = (max(ax, ay)) + r <= f[F_PLAYFIELD]
    return inside, cx, cy, r


@_compiled(
    "void(uint8[:, ::1], uint8[:, :, ::1], float64[::1], int64[::1], "
    "float64[:, ::1], float64[:, :, :, ::1], float64[:, :, ::1], int64[::1], "
    "float64[:, ::1], float64[:, ::1], int64[::1], int64[::1], float64[:, ::1], "
    "float64[:, ::1], int64[::1], int32[:, ::1], int64[:, ::1], uint8[:, ::1])"
)
def draw_view(img, out, f, i, field, grass, scene, order, centres, lim,
              group_starts, group_ids, wheels, wheel_local, wheel_ids, hull, hull_calls,
              palette):
    """The renderer's whole view on the palette canvas ``img``, in stock's drawing order, and
    (``i[I_DOWNSCALE]``) its 2x box filter into ``out``.

    * ``img`` is cleared to the playfield colour, or, where the view reaches past the
      playfield, to black with the playfield square ``field`` (world ``(4, 2)``) on it;
    * the grass patches of the grid ``grass`` whose cell meets the view's bounding box, one
      call;
    * the scene: polygon ``order[r]`` of ``scene`` (world quads) for each rank ``r``, a call per
      group of ranks (``group_starts``, value ``group_ids[g]``), skipping polygons whose
      centre, measured from the canvas centre ``f[F_CULL_X:]``, lies outside
      ``[-lim, lim]``;
    * the wheels (``wheels``: rows ``(x, y, angle, phase)``; ``wheel_local``: the wheel
      polygon), one call if ``i[I_WHEELS_ONE_CALL]`` (all of one colour) else one per wheel
      (values ``wheel_ids``), then the white bands of the tyres (see :func:`car_world`);
    * ``hull_calls`` on the already transformed points ``hull`` (rows as :func:`draw_calls`).

    ``f`` and ``i`` hold the scalars (``F_*`` and ``I_*`` indices). World points are mapped by
    the view transform ``f[F_M:F_M + 6]`` times ``2**8`` as ``cv2.transform`` does
    (``i[I_FUSED]``: with a fused multiply-add) and truncated to int32, as the OpenCV path
    does (``FrameRenderer._fixed``).
    """
    fused = i[I_FUSED] != 0
    cast = i[I_CAST_HIGH : I_CAST_NAN + 1]
    # the OpenCV path's M * 2**8 and M - offsets, elementwise: the same floats
    m1 = np.empty((2, 3))
    m_cull = np.empty((2, 3))
    for r in range(2):
        for c in range(3):
            m1[r, c] = f[F_M + 3 * r + c] * 256.0
            m_cull[r, c] = f[F_M + 3 * r + c] - (f[F_CULL_X + r] if c == 2 else 0.0)
    n_grass = grass.shape[0]
    nw = wheels.shape[0]
    nl = wheel_local.shape[0]
    nv = max(4 * n_grass * n_grass, 4 * scene.shape[0], nw * (nl + 4), hull.shape[0], 4)
    buf = np.empty((nv, 2), np.int32)
    scratch = _edge_scratch(nv)
    inside, cx, cy, r = _background_plan(f)
    if inside:
        img[:, :] = np.uint8(i[I_BACKGROUND])
    else:
        img[:, :] = np.uint8(i[I_BLACK])
        for j in range(4):
            _put_fixed(buf, j, m1, fused, field[j, 0], field[j, 1], cast)
        _fill_call(img, buf, 0, 1, 4, np.uint8(i[I_BACKGROUND]), scratch)
    # grass patches whose cell meets the view's bounding box (FrameRenderer._background_plan)
    g = f[F_GRASS_DIM]
    gx0 = max(0, math.ceil(((cx - r) / g - 1 + 20) / 2))
    gx1 = min(n_grass - 1, math.floor(((cx + r) / g + 20) / 2))
    gy0 = max(0, math.ceil(((cy - r) / g - 1 + 20) / 2))
    gy1 = min(n_grass - 1, math.floor(((cy + r) / g + 20) / 2))
    k = 0
    if gx1 >= gx0 and gy1 >= gy0:
        for gx in range(gx0, gx1 + 1):
            for gy in range(gy0, gy1 + 1):
                for j in range(4):
                    _put_fixed(buf, 4 * k + j, m1, fused, grass[gx, gy, j, 0],
                               grass[gx, gy, j, 1], cast)
                k += 1
    if k:
        _fill_call(img, buf, 0, k, 4, np.uint8(i[I_GRASS]), scratch)
    m = scene.shape[0]
    for grp in range(group_starts.shape[0]):
        r1 = group_starts[grp + 1] if grp + 1 < group_starts.shape[0] else m
        k = 0
        for rank in range(group_starts[grp], r1):
            p = order[rank]
            u, v = _affine(m_cull, fused, centres[p, 0], centres[p, 1])
            if abs(u) <= lim[p, 0] and abs(v) <= lim[p, 1]:
                for j in range(4):
                    _put_fixed(buf, 4 * k + j, m1, fused, scene[p, j, 0], scene[p, j, 1], cast)
                k += 1
        if k:
            _fill_call(img, buf, 0, k, 4, np.uint8(group_ids[grp]), scratch)
    if nw:
        world = np.empty((nw * (nl + 4), 2))
        n_band = car_world(wheels, wheel_local, f[F_STRIPE_X], f[F_STRIPE_D], f[F_WHEEL_R],
                           world)
        for j in range(nw * nl + n_band):
            _put_fixed(buf, j, m1, fused, world[j, 0], world[j, 1], cast)
        if i[I_WHEELS_ONE_CALL]:
            _fill_call(img, buf, 0, nw, nl, np.uint8(wheel_ids[0]), scratch)
        else:
            for w in range(nw):
                _fill_call(img, buf, w * nl, 1, nl, np.uint8(wheel_ids[w]), scratch)
        if n_band:
            _fill_call(img, buf, nw * nl, n_band // 4, 4, np.uint8(i[I_WHITE]), scratch)
    for c in range(hull_calls.shape[0]):
        _fill_call(img, hull, hull_calls[c, 0], hull_calls[c, 1], hull_calls[c, 2],
                   np.uint8(hull_calls[c, 3]), scratch)
    if i[I_DOWNSCALE]:
        downscale_palette(img, palette, out)


@_compiled("void(int64[:, ::1], int64[::1])")
def stack_layers(pairs, layer):
    """Painter's layers from overlapping pairs ``(i, j)``, ``i < j``, sorted by ``j``:
    ``layer[j] = 1 + max(layer[i])`` over the pairs of ``j`` (``layer`` starts at zeros)."""
    n = pairs.shape[0]
    s = 0
    while s < n:
        j = pairs[s, 1]
        top = layer[pairs[s, 0]]
        e = s + 1
        while e < n and pairs[e, 1] == j:
            top = max(top, layer[pairs[e, 0]])
            e += 1
        layer[j] = top + 1
        s = e


@_compiled()
def _column(out, r0, r1, c, paint):
    # out[r0:r1, c : c + 1] = paint, a (r1 - r0, 1, 3) block (explicit loops compile faster)
    for r in range(r0, r1):
        for ch in range(3):
            out[r, c, ch] = paint[r - r0, 0, ch]


@_compiled()
def _hbar(out, r0, r1, val, place, k, sx, full, ends):
    # one horizontal indicator bar (FrameRenderer._draw_indicators, the same operations)
    if abs(val) > 1e-4:
        w = out.shape[1]
        xa, xb = place * 25.0, (place + k * val) * 25.0  # s = WINDOW_W / 40
        if xb < xa:
            xa, xb = xb, xa
        u0 = min(max(math.floor(xa), 0), 1000) * sx
        u1 = min(max(math.floor(xb) + 1, 0), 1000) * sx
        cl, cr = math.floor(u0), min(math.ceil(u1), w) - 1
        if cr < cl:
            return
        if cl == cr:
            _column(out, r0, r1, cl, ends[round((u1 - u0) * 256)])
            return
        _column(out, r0, r1, cl, ends[round((cl + 1 - u0) * 256)])
        _column(out, r0, r1, cr, ends[round((u1 - cr) * 256)])
        for r in range(r0, r1):
            for c in range(cl + 1, cr):
                for ch in range(3):
                    out[r, c, ch] = full[r - r0, c, ch]


@_compiled(
    "void(uint8[:, :, ::1], int64, uint8[:, :, ::1], int64, float64, float64, int64, int64, "
    "float64, uint8[:, :, ::1], uint8[:, :, :, ::1], uint8[:, :, ::1], uint8[:, :, :, ::1], "
    "int64)"
)
def indicator_bars(out, top, block, b0, steer, spin, r0, r1, sx, full0, ends0, full1, ends1,
                   loss):
    """The indicator bar of ``FrameRenderer._draw_indicators`` (its usual case): rows ``top:``
    of ``out`` black, the vertical bars' ``block`` from column ``b0``, and the steering
    (``steer``, the front wheel's joint angle) and angular-velocity (``spin``) bars; then
    ``loss`` levels off every value of ``out``, saturating at 0 (``cv2.subtract``)."""
    out[top:] = 0
    for r in range(block.shape[0]):
        for c in range(block.shape[1]):
            for ch in range(3):
                out[top + r, b0 + c, ch] = block[r, c, ch]
    _hbar(out, r0, r1, steer, 20, -10.0, sx, full0, ends0)
    _hbar(out, r0, r1, spin, 30, -0.8, sx, full1, ends1)
    if loss > 0:
        flat = out.reshape(-1)
        cut = np.uint8(loss)
        for j in range(flat.shape[0]):
            v = flat[j]
            flat[j] = v - cut if v > cut else np.uint8(0)


@_compiled("int64(int64[::1], int64[::1], int64[::1], int64[::1])")
def sort_groups(key, order, rank, starts):
    """The scene's polygons in (layer, colour) order: ``order`` (a stable argsort of ``key``,
    as NumPy's), ``rank`` (its inverse) and ``starts`` (where each run of equal keys begins),
    all written in place; returns the number of runs."""
    o = np.argsort(key, kind="mergesort")  # stable, so the one order NumPy's stable sort gives
    g = 0
    for r in range(key.shape[0]):
        i = o[r]
        order[r] = i
        rank[i] = r
        if r == 0 or key[i] != key[o[r - 1]]:
            starts[g] = r
            g += 1
    return g
