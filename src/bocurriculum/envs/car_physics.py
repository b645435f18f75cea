"""A streamlined Gymnasium ``Car``: the same floats, in less Python time.

:class:`FastCar` is ``gymnasium.envs.box2d.car_dynamics.Car`` with ``step``, ``gas``, ``brake``
and ``steer`` rewritten for speed. It performs the same floating-point operations, in the same
order and on the same operands, so every float it writes (wheel ``omega``, ``phase``, ``gas``,
the joints' motor speeds, the forces given to Box2D, and therefore the whole Box2D state after
``World.Step``) is bit-identical to stock's. What it does differently:

* plain Python floats and :mod:`math` instead of NumPy scalar functions: ``np.sign`` becomes a
  comparison chain with NumPy's semantics (``sign(+-0.0) = 0.0``, ``sign(nan) = nan``),
  ``np.sqrt(np.square(a) + np.square(b))`` becomes ``math.sqrt(a * a + b * b)`` (both correctly
  rounded), ``np.clip(gas, 0, 1)`` a comparison chain with ``np.clip``'s semantics;
* each wheel's joint angle is read from Box2D once, not twice, and its world vectors from one
  call: ``GetWorldVector((1, 0))`` is the rotation ``(c, s)`` (``c * 1 - s * 0``,
  ``s * 1 + c * 0`` in float32), and ``GetWorldVector((0, 1))``, ``(c * 0 - s * 1,
  s * 0 + c * 1)``, is then exactly ``(-s, c)`` unless ``c`` or ``s`` is zero (where the sign
  of a zero could differ, and Box2D is asked);
* Box2D getters are called through the SWIG functions behind pybox2d's properties (for example
  ``b2Body___GetLinearVelocity`` is what ``body.linearVelocity`` calls), and vector
  components are read with ``b2Vec2_x_get`` / ``b2Vec2_y_get``: the same C++ calls without the
  Python property layer;
* constant subexpressions (``FRICTION_LIMIT * 0.6``, ``205000 * SIZE * SIZE``) are computed once
  at import, with the same operations as stock evaluates them on every call.

``tests/envs/test_car_physics.py`` drives both cars side by side (grass, skids, braking, wheel
lock, reversing) and compares every float bit for bit.
"""

from __future__ import annotations

import math

from Box2D import _Box2D as _b2
from Box2D.b2 import bodyDef, staticBody
from gymnasium.envs.box2d.car_dynamics import (
    ENGINE_POWER,
    FRICTION_LIMIT,
    SIZE,
    WHEEL_MOMENT_OF_INERTIA,
    Car,
)

# The C++ calls behind pybox2d's properties and methods (see the module docstring).
world_vector = _b2.b2Body_GetWorldVector  # body.GetWorldVector(v)
linear_velocity = _b2.b2Body___GetLinearVelocity  # body.linearVelocity
position = _b2.b2Body___GetPosition  # body.position
body_angle = _b2.b2Body___GetAngle  # body.angle
angular_velocity = _b2.b2Body___GetAngularVelocity  # body.angularVelocity
apply_force_to_center = _b2.b2Body_ApplyForceToCenter  # body.ApplyForceToCenter(f, wake)
joint_angle = _b2.b2RevoluteJoint___GetJointAngle  # joint.angle
set_motor_speed = _b2.b2RevoluteJoint___SetMotorSpeed  # joint.motorSpeed = s
vec_x = _b2.b2Vec2_x_get  # v[0] / v.x
vec_y = _b2.b2Vec2_y_get  # v[1] / v.y

_create_body = _b2.b2World___CreateBody  # world.CreateBody(body_def)
_create_fixture = _b2.b2Body___CreateFixture  # body.CreateFixture(fixture_def)
_set_user_data = _b2.b2Body___SetUserData  # body.userData = obj
_set_sensor = _b2.b2Fixture___SetSensor  # fixture.sensor = flag
_set_vertex = _b2.b2PolygonShape_set_vertex  # shape.set_vertex(i, x, y)
_set_vertex_count = _b2.b2PolygonShape_vertexCount_set  # shape.vertexCount = n
_polygon_update = _b2.b2PolygonShape___set_vertices_internal  # centroid and normals
_MAX_POLYGON_VERTICES = _b2.b2_maxPolygonVertices


class StaticQuads:
    """Creates the one-fixture static bodies of road tiles and obstacles.

    ``quads(vertices, sensor, **attributes)`` does what CarRacing does for each tile,
    ``fixture_def.shape.vertices = vertices; body = world.CreateStaticBody(fixtures=
    fixture_def); body.userData = body; body.fixtures[0].sensor = sensor``, through the same
    C++ calls in the same order (pybox2d's ``vertices`` setter calls ``set_vertex`` for each
    vertex, sets the count and updates the polygon; ``CreateStaticBody`` creates a body from a
    default static body definition, then the fixture), without the Python layers around them:
    about half the time of a reset's ~300 bodies. The attributes go into the body's
    ``__dict__``, where pybox2d's proxies keep Python attributes.
    """

    def __init__(self, world, fixture_def):
        self.world = world
        self.fixture_def = fixture_def
        self.shape = fixture_def.shape
        self.body_def = bodyDef(type=staticBody)

    def __call__(self, vertices, sensor: bool, **attributes):
        if not 3 <= len(vertices) <= _MAX_POLYGON_VERTICES:  # pybox2d's setter checks this
            raise ValueError(f"a static polygon needs 3 to {_MAX_POLYGON_VERTICES} vertices; "
                             f"got {len(vertices)}")
        shape = self.shape
        for i, (x, y) in enumerate(vertices):
            _set_vertex(shape, i, x, y)
        _set_vertex_count(shape, len(vertices))
        _polygon_update(shape)
        body = _create_body(self.world, self.body_def)
        fixture = _create_fixture(body, self.fixture_def)
        _set_user_data(body, body)
        _set_sensor(fixture, sensor)
        body.__dict__.update(attributes)
        return body


# Stock evaluates these on every call, with these very operations.
_GRASS_FRICTION_LIMIT = FRICTION_LIMIT * 0.6
_FORCE_COEF = 205000 * SIZE * SIZE
_UP = (0, 1)
_RIGHT = (1, 0)


class FastCar(Car):
    """``Car`` with a faster ``step`` (and controls) producing bit-identical floats."""

    def __init__(self, world, init_angle, init_x, init_y):
        super().__init__(world, init_angle, init_x, init_y)
        self._front = self.wheels[0:2]
        self._rear = self.wheels[2:4]

    def gas(self, gas):
        """As ``Car.gas``: rear wheel drive, the throttle moves up by at most 0.1 per call."""
        # np.clip(gas, 0, 1) for a real scalar: the bound where strictly beyond it, else gas
        # (so -0.0 stays -0.0 and nan stays nan, as np.clip does)
        if gas < 0:
            gas = 0.0
        elif gas > 1:
            gas = 1.0
        for w in self._rear:
            diff = gas - w.gas
            diff = min(diff, 0.1)  # gradually increase, but stop immediately
            w.gas += diff

    def brake(self, b):
        """As ``Car.brake``."""
        for w in self.wheels:
            w.brake = b

    def steer(self, s):
        """As ``Car.steer``."""
        front = self._front
        front[0].steer = s
        front[1].steer = s

    def step(self, dt):
        """As ``Car.step``: steering motors, then each wheel's drive, brake and friction force."""
        for w in self.wheels:
            # Steer each wheel
            joint = w.joint
            d = w.steer - joint_angle(joint)
            # np.sign(d)
            sign = 1.0 if d > 0 else (-1.0 if d < 0 else (0.0 if d == 0 else d))
            val = abs(d)
            set_motor_speed(joint, sign * min(50.0 * val, 3.0))

            # Position => friction_limit
            grass = True
            friction_limit = _GRASS_FRICTION_LIMIT  # Grass friction if no tile
            for tile in w.tiles:
                friction_limit = max(friction_limit, FRICTION_LIMIT * tile.road_friction)
                grass = False

            # Force
            side = world_vector(w, _RIGHT)  # (c, s): the wheel's rotation
            side0 = vec_x(side)
            side1 = vec_y(side)
            if side0 and side1:
                # forw = GetWorldVector((0, 1)) = (c * 0 - s * 1, s * 0 + c * 1) in float32,
                # exactly (-s, c) when neither is zero
                forw0 = -side1
                forw1 = side0
            else:  # a zero's sign would depend on the other component: ask Box2D
                forw = world_vector(w, _UP)
                forw0 = vec_x(forw)
                forw1 = vec_y(forw)
            v = linear_velocity(w)
            v0 = vec_x(v)
            v1 = vec_y(v)
            vf = forw0 * v0 + forw1 * v1  # forward speed
            vs = side0 * v0 + side1 * v1  # side speed

            omega = w.omega
            omega += dt * ENGINE_POWER * w.gas / WHEEL_MOMENT_OF_INERTIA / (abs(omega) + 5.0)
            self.fuel_spent += dt * ENGINE_POWER * w.gas

            brake = w.brake
            if brake >= 0.9:
                omega = 0
            elif brake > 0:
                # dir = -np.sign(omega)
                direction = -(
                    1.0 if omega > 0 else (-1.0 if omega < 0 else (0.0 if omega == 0 else omega))
                )
                val = 15 * brake  # BRAKE_FORCE, radians per second
                if abs(val) > abs(omega):
                    val = abs(omega)  # low speed => same as = 0
                omega += direction * val
            w.phase += omega * dt

            wheel_rad = w.wheel_rad
            vr = omega * wheel_rad  # rotating wheel speed
            f_force = -vf + vr  # force direction is direction of speed difference
            p_force = -vs
            f_force *= _FORCE_COEF
            p_force *= _FORCE_COEF
            force = math.sqrt(f_force * f_force + p_force * p_force)

            # Skid trace
            if abs(force) > 2.0 * friction_limit:
                particle = w.skid_particle
                if particle and particle.grass == grass and len(particle.poly) < 30:
                    pos = position(w)
                    particle.poly.append((pos[0], pos[1]))
                elif w.skid_start is None:
                    w.skid_start = position(w)
                else:
                    w.skid_particle = self._create_particle(w.skid_start, position(w), grass)
                    w.skid_start = None
            else:
                w.skid_start = None
                w.skid_particle = None

            if abs(force) > friction_limit:
                f_force /= force
                p_force /= force
                force = friction_limit  # Correct physics here
                f_force *= force
                p_force *= force

            omega -= dt * f_force * wheel_rad / WHEEL_MOMENT_OF_INERTIA
            w.omega = omega

            apply_force_to_center(
                w, (p_force * side0 + f_force * forw0, p_force * side1 + f_force * forw1), True
            )
