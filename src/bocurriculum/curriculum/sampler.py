"""How a training run picks each episode's stage: the :class:`StageSampler` interface and the
registry of samplings (a curriculum's ``sampling`` names its sampler).

A training run (:func:`bocurriculum.training.train`) talks to its sampler only through this
interface, in this order::

    sampler = build_sampler(schedule, config, resumed)  # once per run, before its envs
    sampler.restore(replay_state)        # resuming only: the state its checkpoint saved
    env = sampler.wrap(env, ...)         # every training env, all sharing the sampler
    PPO(...).learn(callback=[..., *sampler.callbacks()])
    #   each reset:        stage, params = sampler.draw()   (by the default wrapper)
    #   each episode end:  sampler.update(Episode(...))      (by the default wrapper)
    replay_state.update(sampler.state())  # at every checkpoint

Built in: ``sequence``, ``uniform`` and ``box`` (:mod:`bocurriculum.curriculum.schedule`), and
Syllabus's ``learning-progress`` and ``plr`` (:mod:`bocurriculum.training.syllabus`, registered
when :mod:`bocurriculum.training` is imported; their names are declared here, so that a
curriculum may name them below that layer). A new sampler subclasses :class:`StageSampler`
and is registered with :func:`register_sampler`; a curriculum that names it then trains with
it. This module knows nothing of Stable-Baselines3 or of any particular environment.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar, Protocol

import gymnasium as gym
import numpy as np

from bocurriculum.errors import ConfigError

# How each episode's stage is chosen. "sequence": by the changepoints (a curriculum proper);
# "uniform": every episode draws one of the stages uniformly (domain randomization over the
# stages); "box": every episode draws each parameter uniformly between its smallest and
# largest value over the stages (domain randomization over the box they span);
# "learning-progress" and "plr": Syllabus's automatic curricula pick a stage per episode
# (bocurriculum.training.syllabus). Only "sequence" uses the stages' starts; the others (and
# every registered one) need every stage to start at 0.
SAMPLINGS = ("sequence", "uniform", "box", "learning-progress", "plr")

#: The module that registers each built-in sampling's sampler (imported, it registers it).
_HOMES = {"sequence": "bocurriculum.curriculum.schedule",
          "uniform": "bocurriculum.curriculum.schedule",
          "box": "bocurriculum.curriculum.schedule",
          "learning-progress": "bocurriculum.training.syllabus",
          "plr": "bocurriculum.training.syllabus"}

class Schedule(Protocol):
    """What a sampler and its wrapper use of a run's schedule (the package's:
    :class:`~bocurriculum.curriculum.schedule.CurriculumSchedule`): the curriculum, the
    counters of finished episodes and timesteps, the generator of per-episode draws, and the
    start of every episode."""

    curriculum: Any
    episodes: int
    timesteps: int
    rng: Any

    def start_episode(self, stage: int, log_change: bool) -> None: ...


#: Every registered sampler by its sampling's name (:func:`register_sampler`).
SAMPLERS: dict[str, type[StageSampler]] = {}


@dataclass(frozen=True)
class Episode:
    """A finished training episode, as a sampler's :meth:`~StageSampler.update` gets it: its
    stage (-1 for parameters that are no stage), parameters, return, length in steps and the
    info of its last step."""

    stage: int
    params: Mapping[str, float]
    ret: float
    length: int
    info: Mapping[str, Any] = field(default_factory=dict)


class StageSampler:
    """How one training run picks the stage of every episode (a curriculum's ``sampling``).

    One instance serves all envs of a run; it holds the run's :class:`CurriculumSchedule`
    (``schedule``: the counters of episodes and timesteps, the stage switches, the generator
    of the per-episode draws, saved in the checkpoint's ``state.json``).

    Override :meth:`draw` (and, to learn from the episodes, :meth:`update`); the default
    :meth:`wrap` puts a :class:`~bocurriculum.curriculum.schedule.CurriculumWrapper` around
    each env, which calls them and records every episode for the exact resume. A sampler that
    brings an env stack of its own (Syllabus's) overrides :meth:`wrap` instead, and then keeps
    the schedule's counters itself.

    Attributes:
        name: the sampling's name, its key in :data:`SAMPLERS`.
        logs_changes: a stage switch is logged whenever the stage changes (a sequence);
            otherwise only the first episode is logged as one.
    """

    name: ClassVar[str] = ""
    logs_changes: ClassVar[bool] = False

    def __init__(self, schedule: Schedule, config: Any = None, resumed: int = 0):
        """``config``: the run's ``StudyConfig`` (``None`` outside a run); ``resumed``: how
        often the run has resumed (0 on its first start)."""
        self.schedule = schedule
        self.curriculum = schedule.curriculum

    @classmethod
    def check(cls, family: Any) -> None:
        """Fail fast, before anything is written, where this sampling cannot train with env
        ``family`` here (an optional extra missing, say). Raises a ``BocurriculumError``."""

    def wrap(self, env: gym.Env, *, rebuild=None, rng_attrs: tuple[str, ...] = (),
             params: dict | None = None) -> gym.Env:
        """The training env stack around one env of the run's family (``rebuild``,
        ``rng_attrs``, ``params``: as :class:`CurriculumWrapper` takes them)."""
        return CurriculumWrapper(env, self, rebuild=rebuild, rng_attrs=rng_attrs, params=params)

    def callbacks(self) -> list:
        """Stable-Baselines3 callbacks the model needs for this sampler (fresh ones, called
        after the run's own)."""
        return []

    def draw(self) -> tuple[int, dict[str, float]]:
        """``(stage, params)`` for an episode that starts now (``stage`` -1 for parameters that
        are no stage). Randomness comes from ``self.schedule.rng`` (saved with the schedule)
        or from a generator of the sampler's own, saved by :meth:`state`."""
        raise NotImplementedError(f"sampler {self.name!r} draws no stage (override draw, or "
                                  "wrap with an env stack of its own)")

    def update(self, episode: Episode) -> None:
        """Learn from a finished episode (after the schedule has counted it)."""

    def state(self) -> dict:
        """What an exact resume needs beyond the schedule, picklable, saved in the
        checkpoint's replay state under keys of the sampler's own (none of ``rng``, ``envs``,
        ``monitor``, ``last_obs``). Taken at a rollout's start."""
        return {}

    def restore(self, state: Mapping | None) -> bool:
        """Put back what :meth:`state` saved, before the envs are built; ``state`` is the
        checkpoint's replay state, ``None`` where it has none. Returns False where it holds
        nothing of this sampler (a checkpoint written before it saved any): the run then goes
        on with a fresh sampler, and warns."""
        return True


def register_sampler(cls: type[StageSampler]) -> type[StageSampler]:
    """Register ``cls`` (a :class:`StageSampler` subclass) under ``cls.name``, so that a
    curriculum whose ``sampling`` is that name trains with it; usable as a class decorator.

    Raises:
        TypeError: where ``cls`` is no :class:`StageSampler` subclass.
        ValueError: where it has no name, or the name is another sampler's.
    """
    if not (isinstance(cls, type) and issubclass(cls, StageSampler)):
        raise TypeError(f"a sampler must be a StageSampler subclass; got {cls!r}")
    name = cls.name
    if not isinstance(name, str) or not name:
        raise ValueError(f"sampler {cls.__name__} needs a name (its class attribute 'name')")
    if SAMPLERS.get(name, cls) is not cls:
        raise ValueError(f"sampling {name!r} is registered already ({SAMPLERS[name].__name__})")
    SAMPLERS[name] = cls
    return cls


def sampling_names() -> tuple[str, ...]:
    """Every sampling a curriculum may name: the built-in ones, then the registered others."""
    return (*SAMPLINGS, *(n for n in SAMPLERS if n not in _HOMES))


def sampler_class(sampling: str) -> type[StageSampler]:
    """The sampler registered for ``sampling``.

    Raises:
        ConfigError: if no sampling has that name.
        LookupError: if it is a built-in one whose module is not imported yet.
    """
    if sampling in SAMPLERS:
        return SAMPLERS[sampling]
    if sampling in _HOMES:
        raise LookupError(f"the sampler of sampling {sampling!r} is registered by "
                          f"{_HOMES[sampling]}: import it first")
    raise ConfigError(f"sampling must be one of {sampling_names()}; got {sampling!r}")


def build_sampler(schedule: Schedule, config: Any = None, resumed: int = 0
                  ) -> StageSampler:
    """The sampler of ``schedule``'s curriculum for one run (see :class:`StageSampler`)."""
    return sampler_class(schedule.curriculum.sampling)(schedule, config, resumed)


# ---------------------------------------------------------------------- the env wrapper that drives a sampler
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
    """Resets its env with the parameters its sampler draws, counts steps and episodes in the
    sampler's schedule and reports every finished episode to the sampler
    (:meth:`StageSampler.update`). A schedule
    (:class:`~bocurriculum.curriculum.schedule.CurriculumSchedule`) given instead of a sampler
    stands for its curriculum's sampler built on it (:func:`build_sampler`).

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

    def __init__(self, env: gym.Env, sampler: StageSampler | Schedule, *,
                 rebuild=None, rng_attrs: tuple[str, ...] = (), params: dict | None = None):
        super().__init__(env)
        if not isinstance(sampler, StageSampler):  # a schedule
            sampler = build_sampler(sampler)
        self.sampler = sampler
        self.schedule = sampler.schedule
        self._stage = 0
        self._return = 0.0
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
        self._stage, params = self.sampler.draw()
        self.schedule.start_episode(self._stage, self.sampler.logs_changes)
        self._psi = dict(params)
        opts = {**params, **(options or {})}
        env_opts = self._apply(opts)  # a rebuilt env took over the generators
        self._record = {"seed": seed, "options": opts, "stage": self._stage,
                        "rng": self._rng_states()}
        self._actions = []
        self._return = 0.0
        obs, info = self.env.reset(seed=seed, options=env_opts)
        info["stage"] = self._stage
        return obs, info

    def step(self, action):
        self._actions.append(np.array(action, copy=True))
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.schedule.timesteps += 1
        self._return += float(reward)
        if terminated or truncated:
            self.schedule.episodes += 1
            info["psi"] = self._psi
            self.sampler.update(Episode(self._stage, self._psi, self._return,
                                        len(self._actions), info))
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
        self._return = 0.0
        for a in self._actions:
            obs, reward, terminated, truncated, _ = self.env.step(a)
            rewards.append(reward)
            self._return += float(reward)
            if terminated or truncated:
                raise RuntimeError("a replayed episode ended before its recorded actions did: "
                                   "the env is not deterministic for this record")
        return obs, rewards
