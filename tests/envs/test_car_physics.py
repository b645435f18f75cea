"""The streamlined car (``FastCar``) against Gymnasium's ``Car``, bit for bit.

Two envs on the same track, one driving Gymnasium's own ``Car`` and one ``FastCar``, get the same
long random drive: full throttle, partial and full (wheel-locking) brakes, hard steering at
speed (skids, skid particles), the grass, solid obstacles. After every step every float of both
cars (bodies, wheel state, joints, skid particles) must be the same bits.
"""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from gymnasium.envs.box2d.car_dynamics import Car

from bocurriculum.envs.car_physics import FastCar
from bocurriculum.envs.car_racing import CarRacingObstacles
from bocurriculum.envs.scripted import TrackFollower


def _bits(x) -> object:
    """A float's exact bits (so -0.0 != 0.0 and nan == nan), recursively for sequences."""
    if isinstance(x, (list, tuple)):
        return tuple(_bits(v) for v in x)
    if x is None or isinstance(x, bool):
        return x
    return struct.pack("<d", float(x))


def _state(car) -> tuple:
    bodies = []
    for b in [car.hull, *car.wheels]:
        bodies.append((
            tuple(b.position), b.angle, tuple(b.linearVelocity), b.angularVelocity,
            b.transform.q.c, b.transform.q.s,
        ))
    wheels = []
    for w in car.wheels:
        skid_start = None if w.skid_start is None else tuple(w.skid_start)
        particle = None if w.skid_particle is None else (
            w.skid_particle.grass, [tuple(p) for p in w.skid_particle.poly])
        wheels.append((
            w.omega, w.phase, w.gas, w.brake, w.steer, w.joint.angle, w.joint.motorSpeed,
            w.joint.speed, len(w.tiles), skid_start, particle,
        ))
    particles = [(p.color, p.grass, [tuple(q) for q in p.poly]) for p in car.particles]
    return _bits(bodies), _bits(wheels), particles, _bits(car.fuel_spent)


def _pair(**kw):
    stock = CarRacingObstacles(obs_type="state", **kw)
    stock.car_class = Car
    fast = CarRacingObstacles(obs_type="state", **kw)
    assert fast.car_class is FastCar
    return stock, fast


class _Drive:
    """Random driving in spells of 5-80 steps: the track follower, full throttle straight on
    (onto the grass at the next turn), hard turns at full throttle (skids), brakes (partial,
    just below and at the 0.9 wheel lock), exact bounds and zeros (-0.0 too), uniform noise."""

    def __init__(self, rng, driver):
        self.rng, self.driver = rng, driver
        self.mode, self.left = 0, 0

    def __call__(self) -> np.ndarray:
        rng = self.rng
        if self.left <= 0:
            self.mode = int(rng.choice(6, p=[0.45, 0.08, 0.15, 0.12, 0.05, 0.15]))
            self.left = int(rng.integers(5, 80))
            self.steer = rng.choice([-1.0, 1.0])
        self.left -= 1
        m = self.mode
        if m == 0:
            return self.driver()
        if m == 1:
            return np.array([0.0, 1.0, 0.0], dtype=np.float32)
        if m == 2:
            return np.array([self.steer, 1.0, 0.0], dtype=np.float32)
        if m == 3:
            return np.array([rng.uniform(-1, 1), 0.0, rng.choice([0.3, 0.8999, 0.9, 1.0])])
        if m == 4:
            return np.array([rng.choice([-1.0, -0.0, 0.0, 1.0]), rng.choice([0.0, 1.0, -0.0]),
                             rng.choice([0.0, -0.0, 1.0])])
        return rng.uniform([-1, 0, 0], [1, 1, 1])


@pytest.mark.parametrize("seed, frame_skip, solid", [(0, 1, False), (1, 2, True), (2, 4, False)])
def test_fast_car_is_bit_identical_to_gymnasium_car(seed, frame_skip, solid):
    rng = np.random.default_rng(seed)
    stock, fast = _pair(obstacle_prob=0.2, solid_obstacles=solid, frame_skip=frame_skip,
                        max_steps=2500)
    stock.reset(seed=seed)
    fast.reset(seed=seed)
    assert type(stock.car) is Car and type(fast.car) is FastCar
    drive = _Drive(rng, TrackFollower(fast, speed=60.0))
    seen = {"grass": 0, "skid": 0, "lock": 0, "particles": 0, "episodes": 0}
    for step in range(2500 // frame_skip * 2):
        a = drive()
        r1 = stock.step(a)
        r2 = fast.step(a)
        assert _state(stock.car) == _state(fast.car), f"step {step}, action {a}"
        assert np.array_equal(r1[0], r2[0]) and r1[1:] == r2[1:], step
        seen["grass"] += any(not w.tiles for w in fast.car.wheels)  # grass friction
        seen["skid"] += any(w.skid_start is not None or w.skid_particle for w in fast.car.wheels)
        seen["lock"] += bool(a[2] >= 0.9)
        seen["particles"] = max(seen["particles"], len(fast.car.particles))
        if r1[2] or r1[3]:
            seen["episodes"] += 1
            stock.reset()
            fast.reset()
            drive.driver.reset()
    assert seen["grass"] > 20 and seen["skid"] > 20 and seen["lock"] > 10 and seen["particles"] > 5


@pytest.mark.parametrize(
    "value", [0.5, 0.0, -0.0, 1.0, 1.5, -0.5, 0.05, 0.95, np.float64(0.3), math.nan]
)
def test_controls_match_gymnasium_car(value):
    """gas (np.clip, +0.1 per call at most), brake and steer store the same values."""
    a = CarRacingObstacles(obs_type="state")
    b = CarRacingObstacles(obs_type="state")
    a.car_class = Car
    a.reset(seed=0)
    b.reset(seed=0)
    for _ in range(3):
        a.car.gas(value)
        b.car.gas(value)
    a.car.brake(value)
    b.car.brake(value)
    a.car.steer(value)
    b.car.steer(value)
    for wa, wb in zip(a.car.wheels, b.car.wheels):
        assert _bits((wa.gas, wa.brake, wa.steer)) == _bits((wb.gas, wb.brake, wb.steer))


def test_static_quads_build_the_bodies_carracing_builds():
    """``StaticQuads`` against CarRacing's ``fd.shape.vertices = quad;
    world.CreateStaticBody(fixtures=fd)``: same polygon (vertices, normals, centroid), same
    static body at the origin, userData the body itself, the sensor flag, the attributes."""
    import Box2D
    from Box2D.b2 import fixtureDef, polygonShape

    from bocurriculum.envs.car_physics import StaticQuads

    def polygon(body):
        shape = body.fixtures[0].shape
        return (_bits([tuple(v) for v in shape.vertices]), _bits([tuple(n) for n in shape.normals]),
                _bits(tuple(shape.centroid)), shape.vertexCount)

    rng = np.random.default_rng(0)
    stock_world, world = Box2D.b2World((0, 0)), Box2D.b2World((0, 0))
    stock_fd, fd = (fixtureDef(shape=polygonShape(vertices=[(0, 0), (1, 0), (1, -1), (0, -1)]))
                    for _ in range(2))
    quads = StaticQuads(world, fd)
    for k in range(50):
        centre = rng.uniform(-300, 300, 2)
        quad = [tuple(centre + d) for d in ([-3, -1], [3, -1.2], [2.5, 1.5], [-2.8, 1])]
        sensor = bool(k % 3)
        stock_fd.shape.vertices = quad
        ref = stock_world.CreateStaticBody(fixtures=stock_fd)
        ref.userData = ref
        ref.fixtures[0].sensor = sensor
        body = quads(quad, sensor, kind="road", idx=k)
        assert polygon(body) == polygon(ref)
        assert body.type == ref.type == Box2D.b2_staticBody
        assert _bits(tuple(body.position)) == _bits(tuple(ref.position)) and body.angle == 0
        assert body.userData is body and body.fixtures[0].sensor is sensor
        assert (body.kind, body.idx) == ("road", k)
        f, g = body.fixtures[0], ref.fixtures[0]
        assert (f.friction, f.restitution, f.density) == (g.friction, g.restitution, g.density)


def test_static_quads_refuse_polygons_box2d_cannot_hold():
    import Box2D
    from Box2D.b2 import fixtureDef, polygonShape

    from bocurriculum.envs.car_physics import StaticQuads

    quads = StaticQuads(Box2D.b2World((0, 0)),
                        fixtureDef(shape=polygonShape(vertices=[(0, 0), (1, 0), (1, 1)])))
    with pytest.raises(ValueError, match="needs 3 to 16 vertices; got 2"):
        quads([(0, 0), (1, 0)], True)
    with pytest.raises(ValueError, match="got 17"):
        quads([(math.cos(k), math.sin(k)) for k in range(17)], True)
