"""A scripted driver that follows the track centre line (pure pursuit).

Used by tests and benchmarks as a policy with known behaviour, and as a sanity baseline: it
needs the env itself (``env.unwrapped``) because it reads the track and the car's pose.
"""

from __future__ import annotations

import math

import numpy as np


class TrackFollower:
    """Steers towards a point ``lookahead`` tiles ahead on the centre line, offset sideways by
    ``lateral`` metres (positive = right), at a target speed (m/s)."""

    def __init__(self, env, lookahead: int = 4, speed: float = 25.0, lateral: float = 0.0):
        self.env = env.unwrapped
        self.lookahead = lookahead
        self.speed = speed
        self.lateral = lateral
        self._idx = 0

    def reset(self) -> None:
        self._idx = 0

    def __call__(self, obs=None) -> np.ndarray:
        env = self.env
        pts = env.track.points
        n = len(pts)
        car = env.car.hull
        pos = np.array(car.position)
        cand = (self._idx + np.arange(-5, 15)) % n
        self._idx = int(cand[np.argmin(((pts[cand, 2:4] - pos) ** 2).sum(1))])
        j = (self._idx + self.lookahead) % n
        beta = pts[j, 1]
        target = pts[j, 2:4] + self.lateral * np.array([math.cos(beta), math.sin(beta)])
        d = target - pos
        theta = car.angle
        # Angle of the target relative to the car's heading (forward is (-sin, cos)).
        rel = math.atan2(d[1], d[0]) - (theta + math.pi / 2)
        rel = (rel + math.pi) % (2 * math.pi) - math.pi
        steer = float(np.clip(-2.0 * rel, -1, 1))
        v = np.array(car.linearVelocity)
        speed = float(np.hypot(*v))
        gas = 0.4 if speed < self.speed else 0.0
        brake = 0.3 if speed > self.speed * 1.3 else 0.0
        return np.array([steer, gas, brake], dtype=np.float32)
