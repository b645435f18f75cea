"""Per-step numeric kernels, compiled with Numba.

An env step does a few hundred float operations on small arrays; as NumPy calls each of them
costs a microsecond or two of call overhead, which was most of the state observation's time.
These kernels do the same operations, on the same operands, in the same order, in compiled
loops, so they give the same floats (IEEE arithmetic without fused multiply-adds: Numba
contracts nothing unless ``fastmath`` is on, and it is off here). What they cannot reproduce
stays with NumPy in the caller: sines and cosines of arrays (NumPy's vectorised ``sin`` may
round differently from the C library's) and ``np.dot`` (its BLAS may fuse). Scalar ``math``
functions are the C library's, as in Python, except ``math.hypot`` (Python has its own, 1 ulp
apart at times), which only feeds the obstacle rays' reach test, whose 1e-3 margin dwarfs an
ulp. The floats are the same for finite inputs; with NaN inputs (a diverged physics step) a
NaN field may come out with the other sign bit, as LLVM may commute an addition's operands.

``tests/envs/test_sensors.py`` checks the observation bit for bit against a plain NumPy
reference implementation. Compiled code is cached on disk (``cache=True``, next to this file
or in Numba's cache directory), so only the first process on a machine pays the compile time;
the local executor's fork server imports this module, and its workers inherit the code.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_PI = math.pi
_TWO_PI = 2 * math.pi
_HALF_PI = math.pi / 2


def _compiled(*signature):
    """``numba.njit`` with the on-disk cache, or without it where Numba finds no writable
    cache directory (e.g. a read-only install and home): then each process compiles. Float
    division by zero gives IEEE infinities and NaN, as in NumPy (``error_model="numpy"``;
    Numba's default raises ``ZeroDivisionError``)."""

    def decorate(fn):
        options = {"nogil": True, "error_model": "numpy"}
        try:
            return njit(*signature, cache=True, **options)(fn)
        except RuntimeError:  # "cannot cache function ...: no locator available"
            return njit(*signature, **options)(fn)

    return decorate


@_compiled()
def _clip(v, lo, hi):
    # Python's min(max(v, lo), hi): max keeps v unless lo > v, min keeps it unless hi < v
    if lo > v:  # noqa: PLR1730  (explicit: the NaN behaviour of Python's max and min)
        v = lo
    if hi < v:  # noqa: PLR1730
        v = hi
    return v


@_compiled()
def _nearest(xs, ys, lo, hi, px, py):
    # the first j in [lo, hi) nearest to (px, py) (np.argmin's pick), and its squared distance
    best = lo
    best_d = math.inf
    for j in range(lo, hi):
        dx = xs[j] - px
        dy = ys[j] - py
        d = dx * dx + dy * dy
        if d < best_d:
            best = j
            best_d = d
    return best, best_d


@_compiled()
def _wrap_rel(b, theta):
    # ((b - theta + pi) % 2pi - pi) / pi, with Python's float modulo
    return ((b - theta + _PI) % _TWO_PI - _PI) / _PI


_F1 = "float64[::1]"
_I1 = "int64[::1]"
_STATE_VECTOR = (
    "Tuple((float32[::1], int64))("
    + ", ".join(
        ["float64"] * 7 + ["int64"] * 4 + ["float64"]
        + [_F1, _F1, "float64[:, :, ::1]", _F1, _F1, _F1, _F1]
        + [_I1, _I1, "float64[:, ::1]", "float64[:, :, ::1]", _F1, _I1, _F1, _F1]
        + ["float64"] * 3
    )
    + ")"
)


# compiled (or loaded from the cache) on import, so that forked workers inherit the code
@_compiled(_STATE_VECTOR)
def state_vector(
    px, py, theta, vx, vy, spin, steer, off_road, start, n, near, lost2,
    pcx, pcy, seg, sn, cs, odx, ody, tile_ptr, tile_obs, ocirc, osides,
    beta_ahead, ahead, next_dist, next_side, ray_range, margin, cone,
):
    """The state vector (``envs.sensors``) but for its lateral offset, and the car's tile.

    Args (all float64 unless noted): the car's position ``px, py``, heading ``theta``,
    velocity ``vx, vy``, angular velocity ``spin``, steering joint angle ``steer``, wheels off
    the road ``off_road`` (int); ``start``: padded index of the last tile minus ``near``;
    ``n`` tiles; ``lost2``: squared distance beyond which the car is lost; ``pcx, pcy``: the
    centre line padded by ``near`` tiles either side; ``seg`` ``(n, 5,
    J)``: per tile, the window's edge segments (start x, start y, direction x, direction y,
    -direction y); ``sn, cs`` ``(9,)``: sine and cosine of the edge rays' angles; ``odx, ody``
    ``(5,)``: the obstacle rays' directions; ``tile_ptr, tile_obs`` (int): the obstacles in
    each tile's window, CSR; ``ocirc`` ``(K, 3)``: their bounding circles; ``osides`` ``(K, 4,
    4)``: their sides (start x, start y, direction x, direction y); ``beta_ahead``: track
    directions, padded ahead; ``ahead`` (int): the tile offsets of the curvature fields;
    ``next_dist, next_side`` ``(n,)``: the next obstacle ahead of each tile.

    Returns ``(float32 vector with 0 for the lateral offset, tile index)``.
    """
    # ------------------------------------------------------------------- the car's tile
    best, best_d = _nearest(pcx, pcy, start, start + 2 * near + 1, px, py)
    if best_d > lost2:  # lost (e.g. far on the grass): global search
        best, best_d = _nearest(pcx, pcy, near, near + n, px, py)
    i = (best - near) % n

    ne = sn.shape[0]
    no = odx.shape[0]
    na = ahead.shape[0]
    f = ne + no  # the scalar fields' first index
    out = np.empty(f + 6 + na + 3, np.float32)
    # ------------------------------------------------------------------------ edge rays
    # ray direction (-sin a, cos a), segment start s and direction e, a = s - car; den =
    # dx ey - dy ex, t = (ax ey - ay ex) / den along the ray, u = (ax dy - ay dx) / den along
    # the segment; a hit is t > 0 and 0 <= u <= 1. Written as the earlier NumPy batch had it:
    # nay = py - sy, den = sn ney - cs ex, tnum = ax ey + nay ex, unum = ax cs - nay sn.
    rows = seg[i]
    m = rows.shape[1]
    for r in range(ne):
        s = sn[r]
        c = cs[r]
        e = ray_range
        for j in range(m):
            ex = rows[2, j]
            ax = rows[0, j] - px
            nay = py - rows[1, j]
            den = s * rows[4, j] - c * ex
            if den == 0:  # parallel: t and u are infinite or nan, never a hit
                continue
            t = (ax * rows[3, j] + nay * ex) / den
            if t > 0 and t < e:
                u = (ax * c - nay * s) / den
                if u * u <= u:
                    e = t
        out[r] = e / ray_range if e < ray_range else 1.0

    # -------------------------------------------------------------------- obstacle rays
    obst = np.full(no, ray_range)
    for q in range(tile_ptr[i], tile_ptr[i + 1]):
        k = tile_obs[q]
        cx = ocirc[k, 0] - px
        cy = ocirc[k, 1] - py
        radius = ocirc[k, 2]
        dist = math.hypot(cx, cy)
        if dist - radius > ray_range + margin:
            continue
        if dist > radius + margin:
            off = (math.atan2(cy, cx) - theta - _HALF_PI + _PI) % _TWO_PI - _PI
            if abs(off) > cone + math.asin(radius / dist) + margin:
                continue
        for side in range(4):
            ax = osides[k, side, 0] - px
            ay = osides[k, side, 1] - py
            ex = osides[k, side, 2]
            ey = osides[k, side, 3]
            tnum = ax * ey - ay * ex
            for r in range(no):
                dx = odx[r]
                dy = ody[r]
                den = dx * ey - dy * ex
                if den == 0:
                    continue
                t = tnum / den
                if t > 0 and t < obst[r]:
                    u = (ax * dy - ay * dx) / den
                    if u >= 0 and u <= 1:
                        obst[r] = t
    for r in range(no):
        out[ne + r] = obst[r] / ray_range

    # ------------------------------------------------------------------ scalar fields
    st = math.sin(theta)
    ct = math.cos(theta)
    out[f] = _clip((-st * vx + ct * vy) / 100.0, -1.0, 1.0)
    out[f + 1] = _clip((ct * vx + st * vy) / 20.0, -1.0, 1.0)
    out[f + 2] = _clip(spin / 5.0, -1.0, 1.0)
    out[f + 3] = _clip(steer / 0.42, -1.0, 1.0)
    out[f + 4] = _wrap_rel(beta_ahead[i], theta)
    out[f + 5] = 0.0  # the lateral offset: the caller's (np.dot)
    for a in range(na):
        out[f + 6 + a] = _wrap_rel(beta_ahead[i + ahead[a]], theta)
    out[f + 6 + na] = next_dist[i]
    out[f + 7 + na] = next_side[i]
    out[f + 8 + na] = _clip(off_road / 4.0, 0.0, 1.0)
    return out, i
