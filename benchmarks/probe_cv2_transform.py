"""Which arithmetic OpenCV's ``cv2.transform`` does on this machine, for the renderer's point
transforms (float64 points, a 2x3 float64 matrix).

A compiled renderer could only take over these transforms, and keep the frames bit-identical,
if it did the same arithmetic. This compares every coordinate OpenCV returns with candidate
formulas, each rounded exactly (a fused multiply-add is computed in rational arithmetic and
rounded once), over random point sets of 1 to 19 and 64 points, and prints how many
coordinates each one reproduces. On the development machine (AVX2) only
``fma(m00, x, m01 y) + m02`` reproduces all 508 of them; the plain ``m00 x + m01 y + m02``
about three quarters (385).

    python benchmarks/probe_cv2_transform.py [--seed 0]
"""

from __future__ import annotations

import argparse
from fractions import Fraction

import cv2
import numpy as np


def fma(a: float, b: float, c: float) -> float:
    """``a * b + c`` rounded once (``float`` of a ``Fraction`` rounds to nearest)."""
    return float(Fraction(a) * Fraction(b) + Fraction(c))


CANDIDATES = {
    "m00 x + m01 y + m02 (plain)": lambda a, b, c, x, y: (a * x + b * y) + c,
    "m00 x + (m01 y + m02)": lambda a, b, c, x, y: a * x + (b * y + c),
    "fma(m00, x, m01 y) + m02": lambda a, b, c, x, y: fma(a, x, b * y) + c,
    "fma(m01, y, m00 x) + m02": lambda a, b, c, x, y: fma(b, y, a * x) + c,
    "fma(m00, x, fma(m01, y, m02))": lambda a, b, c, x, y: fma(a, x, fma(b, y, c)),
    "fma(m00, x, m01 y + m02)": lambda a, b, c, x, y: fma(a, x, b * y + c),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    hits = dict.fromkeys(CANDIDATES, 0)
    total = 0
    for n in [*range(1, 20), 64]:
        pts = rng.uniform(-300, 300, (n, 1, 2))
        m = rng.uniform(-10, 10, (2, 3))
        out = cv2.transform(pts, m)
        for i in range(n):
            x, y = pts[i, 0].tolist()
            for k in range(2):
                a, b, c = m[k].tolist()
                got = float(out[i, 0, k])
                total += 1
                for name, f in CANDIDATES.items():
                    hits[name] += f(a, b, c, x, y) == got
    print(f"cv2 {cv2.__version__}: coordinates reproduced, of {total}")
    for name, h in hits.items():
        print(f"  {name:32s} {h:5d}  {'all' if h == total else ''}")


if __name__ == "__main__":
    main()
