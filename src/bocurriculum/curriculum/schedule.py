"""Applying a curriculum to environments: a shared schedule and a Gymnasium wrapper.

All environments of one training run hold the same :class:`CurriculumSchedule`. Each wrapper
reports its finished episodes (and steps) to it and, at every reset, asks it for the
parameters in force, which it passes to the env through ``reset(options=...)``. Environments
stepped in one process (``DummyVecEnv``) therefore switch exactly at the changepoint: once
``t_i`` episodes have finished in total, every environment's next episode uses ``psi_i``.

A curriculum with per-episode sampling (``uniform`` or ``box``, domain randomization) has the
schedule draw every episode's parameters from its own generator, seeded by the training seed
and saved with the schedule's state, so a run draws the same sequence however it is resumed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np

from bocurriculum.curriculum.core import SAMPLINGS, Curriculum


@dataclass
class StageSwitch:
    """A logged stage change: stage ``stage`` took effect after ``episode`` episodes, at
    ``timestep`` agent timesteps."""

    stage: int
    episode: int
    timestep: int


# Stream of the per-episode draws, apart from every other use of the training seed.
_SAMPLING_STREAM = 0x5CED


class Sampler:
    """How a schedule picks the parameters of each episode (a curriculum's ``sampling``).

    ``draw(curriculum, count, rng)`` returns ``(stage, params)`` for an episode that starts
    after ``count`` episodes (or timesteps, by the curriculum's unit); ``stage`` is -1 for
    parameters that are no stage. ``logs_changes``: a switch is logged whenever the stage
    changes (a sequence); otherwise only the first episode is logged as one. Samplers hold
    no state: the schedule's generator ``rng`` is the only randomness, saved with it.
    """

    name = ""
    logs_changes = False

    def draw(self, curriculum: Curriculum, count: int, rng: np.random.Generator
             ) -> tuple[int, dict[str, float]]:
        raise NotImplementedError


class SequenceSampler(Sampler):
    """The stage in force at the changepoints (a curriculum proper); draws nothing."""

    name = "sequence"
    logs_changes = True

    def draw(self, curriculum, count, rng):
        stage = curriculum.stage_index(count)
        return stage, dict(curriculum.stages[stage].params)


class UniformSampler(Sampler):
    """A stage drawn uniformly every episode (domain randomization over the stages)."""

    name = "uniform"

    def draw(self, curriculum, count, rng):
        stage = int(rng.integers(len(curriculum.stages)))
        return stage, dict(curriculum.stages[stage].params)


class BoxSampler(Sampler):
    """Every parameter drawn uniformly between its smallest and largest value over the stages
    (domain randomization over their box), in the box's parameter order."""

    name = "box"

    def draw(self, curriculum, count, rng):
        return -1, {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in curriculum.box().items()}


#: The samplings a schedule draws itself; ``learning-progress`` and ``plr`` are Syllabus's
#: (:mod:`bocurriculum.training.syllabus`), which picks the stages in its own wrapper.
SAMPLERS: dict[str, Sampler] = {s.name: s for s in (SequenceSampler(), UniformSampler(),
                                                    BoxSampler())}
assert set(SAMPLERS) | {"learning-progress", "plr"} == set(SAMPLINGS)


@dataclass
class CurriculumSchedule:
    """The global counters of a training run and the stage they select.

    ``seed`` (the training seed) seeds the per-episode draws of a ``uniform`` or ``box``
    curriculum; a ``sequence`` curriculum draws nothing. ``stage`` is the stage of the episode
    started last (-1 for a ``box`` draw, which is no stage).
    """

    curriculum: Curriculum
    episodes: int = 0
    timesteps: int = 0
    stage: int = 0
    switches: list[StageSwitch] = field(default_factory=list)
    seed: int = 0

    def __post_init__(self):
        self._rng = np.random.default_rng([_SAMPLING_STREAM, int(self.seed)])

    def _count(self) -> int:
        return self.episodes if self.curriculum.unit == "episodes" else self.timesteps

    def current_params(self) -> dict[str, float]:
        """Parameters for an episode starting now; logs a switch when the stage changes (for
        per-episode sampling only the first episode is logged as one)."""
        sampling = self.curriculum.sampling
        if sampling not in SAMPLERS:
            raise ValueError(f"a {sampling!r} curriculum picks its stages itself (Syllabus); "
                             "it has no schedule of its own")
        sampler = SAMPLERS[sampling]
        stage, params = sampler.draw(self.curriculum, self._count(), self._rng)
        if not self.switches or (sampler.logs_changes and stage != self.stage):
            self.switches.append(StageSwitch(stage, self.episodes, self.timesteps))
        self.stage = stage
        return params

    def state_dict(self) -> dict:
        return {
            "episodes": self.episodes,
            "timesteps": self.timesteps,
            "stage": self.stage,
            "switches": [vars(s) for s in self.switches],
            "rng": self._rng.bit_generator.state,
        }

    def load_state_dict(self, state: dict) -> None:
        self.episodes = int(state["episodes"])
        self.timesteps = int(state["timesteps"])
        self.stage = int(state["stage"])
        self.switches = [StageSwitch(**s) for s in state["switches"]]
        if "rng" in state:  # absent in checkpoints written before per-episode sampling
            self._rng.bit_generator.state = state["rng"]


def _rng_state(rng) -> dict | None:
    return None if rng is None else rng.bit_generator.state


def _set_rng_state(rng, state: dict | None) -> None:
    if state is not None:
        rng.bit_generator.state = state


def capture_rngs(env: gym.Env, attrs: tuple[str, ...] = ()) -> dict:
    """The states of an unwrapped env's ``np_random`` and of its private generators
    ``attrs`` (read from the private attributes: reading ``np_random`` would seed one that
    is unset)."""
    return {"np_random": _rng_state(getattr(env, "_np_random", None)),
            **{a.lstrip("_"): _rng_state(getattr(env, a, None)) for a in attrs}}


def restore_rngs(env: gym.Env, states: dict, attrs: tuple[str, ...] = ()) -> None:
    """Put back what :func:`capture_rngs` read (a generator that was unset is left unset)."""
    if states["np_random"] is None:
        raise ValueError("an episode record without seed needs the env's RNG state")
    env.np_random  # noqa: B018 - creates the generator, then its state is replaced
    _set_rng_state(env._np_random, states["np_random"])
    for attr in attrs:  # None: the env derives it from np_random
        state = states.get(attr.lstrip("_"))
        setattr(env, attr, None)
        if state is not None:
            setattr(env, attr, np.random.default_rng())
            _set_rng_state(getattr(env, attr), state)


class CurriculumWrapper(gym.Wrapper):
    """Resets its env with the schedule's current parameters and reports episodes to it.

    The parameters reach the env as ``reset(options=params)``, or, with ``rebuild`` (a
    callable ``params -> env``, for an env family whose parameters are constructor
    arguments), by a new env made with them whenever they change; the new env takes over the
    old one's random generator, so a seeded run stays seeded. The episode's stage is added to
    ``info`` as ``stage`` and, at its end, its parameters as ``psi``.

    It also records what its episode in progress needs to be replayed exactly: the env's
    random-generator states before the reset (``np_random`` and the private generators named
    by ``rng_attrs``), the reset's seed and parameters, and every action since
    (:meth:`episode_record`). :meth:`replay` rebuilds that episode in a fresh env, which is
    how an interrupted training run resumes as if it had never stopped. Replayed steps are
    not counted by the schedule.
    """

    def __init__(self, env: gym.Env, schedule: CurriculumSchedule, *,
                 rebuild=None, rng_attrs: tuple[str, ...] = (), params: dict | None = None):
        super().__init__(env)
        self.schedule = schedule
        self._stage = 0
        self._record: dict | None = None
        self._actions: list[np.ndarray] = []
        self._rebuild = rebuild
        self._rng_attrs = tuple(rng_attrs)
        self._built_with = dict(params) if params is not None else None
        self._psi: dict = {}

    def _rng_states(self) -> dict:
        return capture_rngs(self.env.unwrapped, self._rng_attrs)

    def _apply(self, params: dict) -> dict | None:
        """Rebuild the env for ``params`` if needed; the reset options to pass."""
        if self._rebuild is None:
            return params
        if params != self._built_with:
            old = self.env
            new = self._rebuild(params)
            if getattr(old.unwrapped, "_np_random", None) is not None:
                new.unwrapped._np_random = old.unwrapped._np_random
            old.close()
            self.env = new
            self._built_with = dict(params)
        return None

    def reset(self, *, seed=None, options=None):
        params = self.schedule.current_params()
        self._stage = self.schedule.stage
        self._psi = dict(params)
        opts = {**params, **(options or {})}
        env_opts = self._apply(opts)  # a rebuilt env took over the generators
        self._record = {"seed": seed, "options": opts, "stage": self._stage,
                        "rng": self._rng_states()}
        self._actions = []
        obs, info = self.env.reset(seed=seed, options=env_opts)
        info["stage"] = self._stage
        return obs, info

    def step(self, action):
        self._actions.append(np.array(action, copy=True))
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.schedule.timesteps += 1
        if terminated or truncated:
            self.schedule.episodes += 1
            info["psi"] = self._psi
        info["stage"] = self._stage
        return obs, reward, terminated, truncated, info

    def episode_record(self) -> dict:
        """The episode in progress as plain data (JSON-ready): see :meth:`replay`."""
        if self._record is None:
            raise RuntimeError("no episode to record: call reset() first")
        return {**self._record,
                "actions": [a.tolist() for a in self._actions],
                "action_dtype": str(self._actions[0].dtype) if self._actions else "float32"}

    def replay(self, record: dict) -> tuple[np.ndarray, list[float]]:
        """Rebuild the episode of ``record`` (from :meth:`episode_record`): the same reset,
        then the same actions. Returns the last observation and the rewards of the replayed
        steps; the schedule's counters are left alone (they were restored with it)."""
        env_opts = self._apply(dict(record["options"]))
        u = self.env.unwrapped
        rng = record["rng"]
        if record["seed"] is None:
            restore_rngs(u, rng, self._rng_attrs)
        self._stage = int(record["stage"])
        self._psi = dict(record["options"])
        self._record = {k: record[k] for k in ("seed", "options", "stage", "rng")}
        obs, _ = self.env.reset(seed=record["seed"], options=env_opts)
        dtype = np.dtype(record.get("action_dtype", "float32"))
        self._actions = [np.asarray(a, dtype=dtype) for a in record["actions"]]
        rewards = []
        for a in self._actions:
            obs, reward, terminated, truncated, _ = self.env.step(a)
            rewards.append(reward)
            if terminated or truncated:
                raise RuntimeError("a replayed episode ended before its recorded actions did: "
                                   "the env is not deterministic for this record")
        return obs, rewards
