"""The compiled kernels' scalar helpers against the Python expressions they stand for.

``tests/envs/test_sensors.py`` checks whole observations bit for bit; this pins the corner
cases that random states rarely reach: Python's float modulo (sign of the divisor, exact
multiples of 2 pi, signed zeros) and ``min(max(v, -1.0), 1.0)`` with NaN and infinities.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from bocurriculum.envs.kernels import _clip, _wrap_rel

SPECIAL = [0.0, -0.0, 1.0, -1.0, math.pi, -math.pi, 2 * math.pi, -2 * math.pi, 3 * math.pi,
           -3 * math.pi, 1e-300, -1e-300, 1e300, -1e300, math.inf, -math.inf, math.nan,
           float(np.nextafter(math.pi, 0.0)), float(np.nextafter(-math.pi, 0.0)), 7.0, -7.0]


def _same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or (a == b and math.copysign(1, a) ==
                                                math.copysign(1, b))


@pytest.mark.parametrize("b", SPECIAL)
def test_wrap_is_pythons_float_modulo(b):
    rng = np.random.default_rng(0)
    for theta in SPECIAL + rng.uniform(-20, 20, 200).tolist():
        want = ((b - theta + math.pi) % (2 * math.pi) - math.pi) / math.pi
        got = _wrap_rel(b, theta)
        assert _same(got, want), (b, theta, got, want)


@pytest.mark.parametrize("v", SPECIAL + [0.5, -0.5, 1.0000001, -1.0000001])
def test_clip_is_pythons_min_max(v):
    assert _same(_clip(v, -1.0, 1.0), min(max(v, -1.0), 1.0))
    assert _same(_clip(v, 0.0, 1.0), min(max(v, 0.0), 1.0))


def test_compiles_without_a_cache_directory():
    # a function without a source file: Numba has nowhere to cache it (as for a read-only
    # install), so the kernels compile in memory instead of failing at import
    from numba import njit

    from bocurriculum.envs.kernels import _compiled

    scope: dict = {}
    exec("def twice(x):\n    return 2.0 * x\n", scope)  # noqa: S102  (no source file, on purpose)
    with pytest.raises(RuntimeError, match="cannot cache"):
        njit(cache=True)(scope["twice"])
    assert _compiled("float64(float64)")(scope["twice"])(1.5) == 3.0
