"""CarRacing with static obstacles and a variable track turn rate.

Description:
    Gymnasium's CarRacing (same car model, same Box2D physics, same track algorithm) with two
    environment parameters: the track turn rate ``kappa`` (``turn_rate``), which sets how sharp
    the turns are, and the probability ``p`` (``obstacle_prob``) that a road tile carries a
    rectangular obstacle covering half of the road. With ``turn_rate=0.31, obstacle_prob=0``
    it reproduces ``CarRacing-v3`` exactly for the same seed and actions.

Action Space:
    ``Box([-1, 0, 0], [1, 1, 1])``: steering (-1 left, +1 right), gas, brake. ``step`` takes
    any array-like of 3 real numbers (float32 or float64 arrays, lists, tuples): finite values
    outside the box, however large, are clipped to it (``[5, -2, 1e30]`` acts as
    ``[1, 0, 1]``), so an in-range action acts exactly as in ``CarRacing-v3``. NaN, infinite,
    non-numeric or wrongly shaped actions raise a ``ValueError`` that shows the action, its
    shape and the expected shape and ranges.

Observation Space:
    ``obs_type="pixels"``: ``(96, 96, 3)`` uint8, CarRacing-v3's car-centred view, obstacles in
    red, drawn by the package's own renderer. ``obs_type="state"``: a float32 vector of
    ``bocurriculum.envs.sensors.STATE_SIZE`` fields documented in that module.

Rewards:
    -0.1 every physics step, +1000/N for each road tile visited for the first time (N road
    tiles), -50 each time the car first touches an obstacle (each obstacle counts once),
    -100 (replacing that step's reward, as CarRacing does) for leaving the playfield.

Episode End:
    Terminated when every tile is visited or the car comes back to the start having visited
    ``lap_complete_percent`` of them (lap complete), or when it leaves the playfield.
    Truncated after ``max_steps`` physics steps (1000 = 20 s of driving, whatever ``frame_skip``).

Arguments:
    turn_rate, obstacle_prob, obs_type, render_mode, solid_obstacles, frame_skip, max_steps,
    lap_complete_percent: see :class:`CarRacingObstacles`.

Info:
    At every step, cumulative over the episode: ``tiles_visited``, ``tiles_total``,
    ``obstacles``, ``collisions``, ``grass_steps`` (steps on which no wheel touches a road
    tile nor an obstacle, i.e. the car is off the road), ``steps`` (physics steps),
    ``lap_complete``, ``out_of_playfield``, ``turn_rate``, ``obstacle_prob``.

Version History:
    v0: first version.
"""

from __future__ import annotations

import math
import numbers
import reprlib
from typing import ClassVar

import Box2D
import gymnasium as gym
import numpy as np
from Box2D import _Box2D as _b2
from Box2D.b2 import contactListener, fixtureDef, polygonShape
from gymnasium import spaces

from bocurriculum.envs.car_physics import FastCar, StaticQuads, position, vec_x, vec_y
from bocurriculum.envs.obstacles import place_obstacles, split_tile
from bocurriculum.envs.params import validate_params
from bocurriculum.envs.sensors import STATE_SIZE, TrackSensors
from bocurriculum.envs.track import PLAYFIELD, Track, generate_track
from bocurriculum.errors import ConfigError, check_range

FPS = 50
ROAD_COLOR = np.array([102, 102, 102], dtype=np.uint8)
OBSTACLE_COLOR = np.array([235, 80, 80], dtype=np.uint8)
KERB_COLORS = (np.array([255, 255, 255], np.uint8), np.array([255, 0, 0], np.uint8))
# CarRacing's road tile shades, tile i has _TILE_COLORS[i % 3] (its expression, computed once)
_TILE_COLORS = tuple(np.uint8(ROAD_COLOR + 0.01 * k * 255) for k in range(3))
COLLISION_PENALTY = 50.0
OUT_OF_PLAYFIELD_REWARD = -100.0
STEP_PENALTY = 0.1
DT = 1.0 / FPS  # the physics step (s), as CarRacing computes it
# Separates the obstacle stream from the track stream of the same episode seed.
_OBSTACLE_STREAM = 0x0B57AC1E
# The action box as float64, so clipping a float64 action needs no dtype promotion.
_ACTION_LOW = np.array([-1.0, 0.0, 0.0])
_ACTION_HIGH = np.array([1.0, 1.0, 1.0])
_REAL_KINDS = "biuf"  # NumPy dtype kinds an action may have: bool, (unsigned) integer, float
_FAST_DTYPES = (np.dtype(np.float32), np.dtype(np.float64))  # actions checked without NumPy
_isfinite = math.isfinite
# The C++ calls behind ``contact.fixtureA`` / ``.fixtureB``, ``fixture.body``, ``body.userData``.
_fixture_a = _b2.b2Contact___GetFixtureA
_fixture_b = _b2.b2Contact___GetFixtureB
_fixture_body = _b2.b2Fixture___GetBody
_user_data = _b2.b2Body___GetUserData


def _is_real(arr: np.ndarray) -> bool:
    """Whether ``arr`` holds real numbers: a bool, integer or float dtype, or Python numbers
    (an object array, e.g. from a list with an int beyond int64)."""
    kind = arr.dtype.kind
    if kind in _REAL_KINDS:
        return True
    return kind == "O" and all(isinstance(v, numbers.Real) for v in arr.flat)


def _bad_action_message(action) -> str:
    """Why ``action`` is refused: its value (abridged), type, shape and dtype, and what is
    expected."""
    try:
        arr = np.asarray(action)
    except (TypeError, ValueError):  # ragged nested lists
        shown, why = reprlib.repr(action), "not an array of numbers"
    else:
        shown = np.array2string(arr, threshold=12, edgeitems=3, separator=", ")
        if arr.shape != (3,):
            why = f"shape {arr.shape}"
        elif not _is_real(arr):
            why = f"dtype {arr.dtype}, not real numbers"
        else:
            why = "not finite as float64"
    return (
        f"action must be 3 finite real numbers, shape (3,): steer in [-1, 1], gas in [0, 1], "
        f"brake in [0, 1] (finite values outside are clipped); got {shown} "
        f"({type(action).__name__}: {why})"
    )


class _Contacts(contactListener):
    """Routes Box2D contact events to the env (a fresh one per episode, as CarRacing does)."""

    def __init__(self, env: CarRacingObstacles):
        contactListener.__init__(self)
        self.env = env
        self._on_contact = env._on_contact

    def BeginContact(self, contact):
        self._on_contact(contact, True)

    def EndContact(self, contact):
        self._on_contact(contact, False)


class CarRacingObstacles(gym.Env):
    """CarRacing with obstacles and turn rate; see the module docstring."""

    metadata: ClassVar[dict] = {"render_modes": ["human", "rgb_array"], "render_fps": FPS}
    #: The car model: Gymnasium's ``Car`` with a faster, bit-identical ``step``
    #: (:mod:`bocurriculum.envs.car_physics`). Tests set Gymnasium's own ``Car`` to compare.
    car_class: ClassVar[type] = FastCar

    def __init__(
        self,
        turn_rate: float = 0.31,
        obstacle_prob: float = 0.05,
        obs_type: str = "pixels",
        render_mode: str | None = None,
        solid_obstacles: bool = False,
        frame_skip: int = 1,
        max_steps: int = 1000,
        lap_complete_percent: float = 0.95,
    ):
        self.turn_rate, self.obstacle_prob = validate_params(turn_rate, obstacle_prob)
        if obs_type not in ("pixels", "state"):
            raise ConfigError(f"obs_type must be 'pixels' or 'state'; got {obs_type!r}")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ConfigError(
                f"render_mode must be None, 'rgb_array' or 'human'; got {render_mode!r}"
            )
        for name, value in (("frame_skip", frame_skip), ("max_steps", max_steps)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigError(f"{name} must be an integer >= 1; got {value!r}")
        self.lap_complete_percent = check_range("lap_complete_percent", lap_complete_percent, 0, 1)
        self.obs_type = obs_type
        self.render_mode = render_mode
        self.solid_obstacles = bool(solid_obstacles)
        self.frame_skip = frame_skip
        self.max_steps = max_steps

        self.action_space = spaces.Box(
            np.array([-1, 0, 0], dtype=np.float32), np.array([1, 1, 1], dtype=np.float32)
        )
        if obs_type == "pixels":
            self.observation_space = spaces.Box(0, 255, (96, 96, 3), dtype=np.uint8)
        else:
            self.observation_space = spaces.Box(-1.0, 1.0, (STATE_SIZE,), dtype=np.float32)

        self.world = Box2D.b2World((0, 0))
        self._fd_tile = fixtureDef(shape=polygonShape(vertices=[(0, 0), (1, 0), (1, -1), (0, -1)]))
        self._quads = StaticQuads(self.world, self._fd_tile)
        self._bodies: list = []
        self.car: FastCar | None = None
        self.track: Track | None = None
        self.obstacles: list = []
        self._obstacle_rng: np.random.Generator | None = None
        self._frame_renderer = None
        self._video_renderer = None
        self._window = None

    # ------------------------------------------------------------------ episode setup
    def _destroy(self) -> None:
        for body in self._bodies:
            self.world.DestroyBody(body)
        self._bodies = []
        if self.car is not None:
            self.car.destroy()
            self.car = None

    def _static_quad(self, vertices, sensor: bool, **attributes):
        body = self._quads(vertices, sensor, **attributes)
        self._bodies.append(body)
        return body

    def _build(self, track: Track) -> None:
        """Create the Box2D bodies and the drawing list of ``track`` and its obstacles."""
        by_tile = {o.tile: o for o in self.obstacles}
        polys, colors, obstacle_quads = [], [], []
        self._tile_poly = np.zeros(len(track), dtype=np.int64)
        pending = []
        road_quads = track.road_quads()
        for i in range(len(track)):
            quad = road_quads[i]
            if i in by_tile:
                c1, c2 = tuple(track.points[i, 2:4]), tuple(track.points[i - 1, 2:4])
                obstacle_quad, quad = split_tile(quad, c1, c2, by_tile[i].side)
                pending.append(obstacle_quad)
            # recolored: whether a wheel has touched it (then it is ROAD_COLOR)
            self._static_quad(quad, sensor=True, kind="road", idx=i, road_visited=False,
                              road_friction=1.0, recolored=False)
            self._tile_poly[i] = len(polys)
            polys.append(quad)
            colors.append(_TILE_COLORS[i % 3])
            if track.border[i]:
                polys.append(track.kerb_vertices(i))
                colors.append(KERB_COLORS[i % 2])
        # Obstacle bodies come after all tiles, so without obstacles the world is CarRacing's.
        for k, quad in enumerate(pending):
            self._static_quad(quad, sensor=not self.solid_obstacles, kind="obstacle", idx=k,
                              hit=False, road_friction=1.0)
            polys.append(quad)
            colors.append(OBSTACLE_COLOR)
            obstacle_quads.append(quad)
        self.scene_polygons = np.asarray(polys, dtype=np.float64)
        self.scene_colors = np.asarray(colors, dtype=np.uint8)
        self._sensors = (
            TrackSensors(track, self.obstacles, obstacle_quads) if self.obs_type == "state" else None
        )
        for renderer in (self._frame_renderer, self._video_renderer):
            if renderer is not None:
                renderer.set_scene(self.scene_polygons, self.scene_colors)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode. ``options`` may set ``turn_rate`` and ``obstacle_prob``, which then
        hold for this and later episodes (this is how a curriculum drives the env)."""
        super().reset(seed=seed)
        if options:
            unknown = set(options) - {"turn_rate", "obstacle_prob"}
            if unknown:
                raise ConfigError(
                    f"reset options may only set 'turn_rate' and 'obstacle_prob'; got "
                    f"{sorted(unknown)}"
                )
            self.turn_rate, self.obstacle_prob = validate_params(
                options.get("turn_rate", self.turn_rate),
                options.get("obstacle_prob", self.obstacle_prob),
            )
        if seed is not None or self._obstacle_rng is None:
            entropy = seed if seed is not None else int(self.np_random.bit_generator.random_raw())
            self._obstacle_rng = np.random.default_rng([_OBSTACLE_STREAM, entropy])
        self._destroy()
        self._listener = _Contacts(self)  # kept referenced: Box2D holds only a weak pointer
        self.world.contactListener = self._listener
        self.reward = 0.0
        self.prev_reward = 0.0
        self.tile_visited_count = 0
        self.collisions = 0
        self.grass_steps = 0
        self.steps = 0
        self.t = 0.0
        self.new_lap = False
        self.out_of_playfield = False
        self._wheels_on_road = [0, 0, 0, 0]

        self.track = generate_track(self.np_random, self.turn_rate)
        self.obstacles = place_obstacles(self._obstacle_rng, self.track, self.obstacle_prob)
        if self.obs_type == "pixels" and self._frame_renderer is None:
            self._frame_renderer = self._make_renderer(96, 96)
        if self.render_mode is not None and self._video_renderer is None:
            self._video_renderer = self._make_renderer(600, 400)
        self._build(self.track)
        self.car = self.car_class(self.world, *self.track.points[0, 1:4])
        self.car.hull.userData = self.car.hull
        for k, wheel in enumerate(self.car.wheels):
            wheel.wheel_index = k
        # CarRacing takes one physics step without action (and without reward) on reset.
        self._physics_step()
        return self._observe(), self._info()

    @staticmethod
    def _make_renderer(width: int, height: int):
        from bocurriculum.envs.render import FrameRenderer

        return FrameRenderer(width, height)

    # ------------------------------------------------------------------ contacts
    def _on_contact(self, contact, begin: bool) -> None:
        # contact.fixtureA.body.userData, contact.fixtureB.body.userData
        u1 = _user_data(_fixture_body(_fixture_a(contact)))
        u2 = _user_data(_fixture_body(_fixture_b(contact)))
        # Our tiles and obstacles keep "kind" in their __dict__ (StaticQuads); a dict lookup
        # is cheaper than getattr's failed lookup on the car's bodies (~1.4 contacts per step).
        # Every body of this world has a pybox2d body (or None) as its userData.
        if u1 is not None and "kind" in u1.__dict__:
            tile, obj = u1, u2
        elif u2 is not None and "kind" in u2.__dict__:
            tile, obj = u2, u1
        else:
            return
        if obj is None:
            return
        wheel = "tiles" in obj.__dict__
        if wheel:  # road tiles and obstacles are both "not grass"
            self._wheels_on_road[obj.wheel_index] += 1 if begin else -1
        if tile.kind == "road":
            # CarRacing recolours any touched tile to the plain road colour (once is enough:
            # later recolours change nothing).
            if not tile.recolored:
                tile.recolored = True
                self._set_color(self._tile_poly[tile.idx], ROAD_COLOR)
            if not wheel:
                return
            if begin:
                obj.tiles.add(tile)
                if not tile.road_visited:
                    tile.road_visited = True
                    self.reward += 1000.0 / len(self.track)
                    self.tile_visited_count += 1
                    if (
                        tile.idx == 0
                        and self.tile_visited_count / len(self.track) > self.lap_complete_percent
                    ):
                        self.new_lap = True
            else:
                obj.tiles.discard(tile)
            return
        # An obstacle: the car (hull or a wheel) touching it for the first time is a collision.
        is_car = wheel or (self.car is not None and obj is self.car.hull)
        if not is_car:
            return
        if begin and not tile.hit:
            tile.hit = True
            self.collisions += 1
            self.reward -= COLLISION_PENALTY
        if wheel:  # obstacles have ordinary road grip
            if begin:
                obj.tiles.add(tile)
            else:
                obj.tiles.discard(tile)

    def _set_color(self, index: int, color) -> None:
        self.scene_colors[index] = color
        for renderer in (self._frame_renderer, self._video_renderer):
            if renderer is not None:
                renderer.set_color(index, color)

    # ------------------------------------------------------------------ stepping
    def _physics_step(self) -> None:
        self.car.step(DT)
        self.world.Step(DT, 6 * 30, 2 * 30)
        self.t += DT

    def step(self, action):
        car = self.car
        if car is None:
            raise RuntimeError("call reset() before step()")
        steer, gas, brake = self._check_action(action)
        world = self.world
        hull = car.hull
        wheels_on_road = self._wheels_on_road
        n_tiles = len(self.track)
        total = 0.0
        terminated = False
        # Car.steer and Car.brake only store their value, so once per agent step is as good as
        # every physics step.
        car.steer(-steer)
        car.brake(brake)
        for _ in range(self.frame_skip):
            # Every physics step, as CarRacing does: Car.gas moves the throttle by at most 0.1
            # per call, so applying it once per agent step would slow down acceleration.
            car.gas(gas)
            car.step(DT)
            world.Step(DT, 6 * 30, 2 * 30)
            self.t += DT
            self.steps += 1
            if sum(wheels_on_road) == 0:
                self.grass_steps += 1
            self.reward -= STEP_PENALTY
            car.fuel_spent = 0.0
            step_reward = self.reward - self.prev_reward
            self.prev_reward = self.reward
            if self.tile_visited_count == n_tiles or self.new_lap:
                terminated = True
            pos = position(hull)  # x, y = car.hull.position
            if abs(vec_x(pos)) > PLAYFIELD or abs(vec_y(pos)) > PLAYFIELD:
                terminated = True
                self.out_of_playfield = True
                step_reward = OUT_OF_PLAYFIELD_REWARD
            total += step_reward
            if terminated or self.steps >= self.max_steps:
                break
        truncated = not terminated and self.steps >= self.max_steps
        if self.render_mode == "human":
            self.render()
        return self._observe(), total, terminated, truncated, self._info()

    def _check_action(self, action) -> tuple[float, float, float]:
        """``action`` as 3 floats (steer, gas, brake) clipped to the action space;
        ``ValueError`` where it is not 3 finite real numbers. This runs on every step: a float32
        or float64 array of shape (3,) takes a path without NumPy calls, with the same result
        as the general path (the same values as ``np.minimum(np.maximum(a, low), high)``)."""
        if type(action) is np.ndarray and action.shape == (3,) and action.dtype in _FAST_DTYPES:
            s, g, b = action.tolist()  # exact: float32 -> Python float is float64 conversion
            if not (_isfinite(s) and _isfinite(g) and _isfinite(b)):
                raise ValueError(_bad_action_message(action))
            # np.maximum / np.minimum: the second operand unless the first is strictly beyond
            # it (so -0.0 against a bound of 0.0 gives 0.0, as NumPy does)
            s = max(-1.0, s)
            s = min(1.0, s)
            g = max(0.0, g)
            g = min(1.0, g)
            b = max(0.0, b)
            b = min(1.0, b)
            return s, g, b
        try:
            values = np.asarray(action)
        except (TypeError, ValueError):  # ragged nested lists
            raise ValueError(_bad_action_message(action)) from None
        if values.shape != (3,) or not _is_real(values):
            raise ValueError(_bad_action_message(action))
        try:
            values = values.astype(np.float64)
        except OverflowError:  # a Python int beyond float64 (object dtype)
            values = np.full(3, np.inf)
        if not np.isfinite(values).all():
            raise ValueError(_bad_action_message(action))
        np.maximum(values, _ACTION_LOW, out=values)  # clip in place (np.clip costs more)
        s, g, b = np.minimum(values, _ACTION_HIGH, out=values).tolist()
        return s, g, b

    def _observe(self) -> np.ndarray:
        if self.obs_type == "state":
            w = self._wheels_on_road
            return self._sensors.observe(self.car, (not w[0]) + (not w[1]) + (not w[2]) + (not w[3]))
        return self._frame_renderer.render(self.car, self.t)

    def _info(self) -> dict:
        return {
            "tiles_visited": self.tile_visited_count,
            "tiles_total": len(self.track),
            "obstacles": len(self.obstacles),
            "collisions": self.collisions,
            "grass_steps": self.grass_steps,
            "steps": self.steps,
            "lap_complete": bool(
                self.tile_visited_count == len(self.track) or self.new_lap
            ),
            "out_of_playfield": self.out_of_playfield,
            "turn_rate": self.turn_rate,
            "obstacle_prob": self.obstacle_prob,
        }

    # ------------------------------------------------------------------ rendering
    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        if self.car is None:
            raise RuntimeError("call reset() before render()")
        frame = self._video_renderer.render(self.car, self.t)
        if self.render_mode == "rgb_array":
            return frame
        self._show(frame)
        return None

    def _show(self, frame: np.ndarray) -> None:
        try:
            import pygame
        except ImportError as err:  # pragma: no cover - pygame comes with gymnasium[box2d]
            raise ImportError("render_mode='human' needs pygame: pip install pygame") from err
        if self._window is None:
            pygame.display.init()
            self._window = pygame.display.set_mode((frame.shape[1], frame.shape[0]))
        pygame.event.pump()
        self._window.blit(pygame.surfarray.make_surface(frame.swapaxes(0, 1)), (0, 0))
        pygame.display.flip()

    def close(self):
        self._destroy()
        if self._window is not None:
            import pygame

            pygame.display.quit()
            self._window = None
