"""Syllabus's automatic curricula (``syllabus-rl`` 0.7, the optional extra ``[syllabus]``).

A curriculum with ``sampling="learning-progress"`` or ``sampling="plr"`` lets a Syllabus
curriculum pick the stage of every training episode: their samplers
(:class:`LearningProgressSampler`, :class:`PLRSampler`, both a :class:`SyllabusCurriculum`)
are :class:`~bocurriculum.curriculum.sampler.StageSampler` s, registered when this module is
imported (``bocurriculum.training`` imports it). Everything that touches Syllabus lives in this
module, and Syllabus is imported only when such a run is built, so the package works without
the extra; the samplers' ``check`` (:func:`require_syllabus`) fails fast, before any
training, when it is missing.

Task space: the curriculum's stages, ``DiscreteTaskSpace(len(stages))``; task ``i`` resets the
env with ``options = curriculum.stages[i].params``.

Env stack (one per vector env, all in one process under ``LockstepVecEnv``, a lean
``DummyVecEnv``)::

    CarRacingObstacles
    -> StageTaskWrapper       a Syllabus ``TaskWrapper``: task -> reset options; sets
                              info["stage"] (the task index) and info["task_completion"]
    -> GymnasiumSyncWrapper   Syllabus's sync wrapper: every reset takes its task from the
                              curriculum's queue, every finished episode is sent back
    -> SyllabusEnv            starts the curriculum's thread at the first reset (after the
                              model exists), keeps the run's CurriculumSchedule counters,
                              reports a dead curriculum thread instead of hanging

The curriculum runs behind ``make_multiprocessing_curriculum`` (a ``CurriculumSyncWrapper``):
a background thread that answers each env's task request and feeds the episode updates to
the curriculum. Each finished episode requests the next task, so every reset waits for the
draw its own episode end asked for.

Feedback (what reaches the curriculum):

- ``learning-progress``: Syllabus's ``OnlineLearningProgress`` (Kanitscheider et al. 2021),
  fed per episode: the episode's success is
  the env family's ``task_completion(info)`` at its last step (CarRacing's: the share of the
  track's tiles visited, in [0, 1]; 1 is a full lap; 0 for a family without one), sent as
  ``info["task_completion"]`` with Syllabus's episode update. Raw returns are not used: their
  scale depends on the stage and the learning-progress reweighting expects a success rate.
  Every :data:`LP_UPDATE_EPISODES` episodes the per-task mean success updates the fast and
  slow moving averages; their gap (learning progress) sets the sampling distribution, mixed
  with 25 % uniform.
- ``plr``: Syllabus's ``CentralPrioritizedLevelReplay`` (Jiang et al. 2021), scoring each
  stage by the L1 value loss (mean |GAE|) of its episodes, fed after every PPO rollout with the
  rollout's rewards, dones, PPO's value estimates and each step's task
  (:func:`plr_callback`); a fixed replay schedule (the default proportionate one needs
  Robust PLR's evaluator in 0.7), rank transform, temperature 0.1, staleness 0.1.

Workarounds for Syllabus 0.7 with NumPy 2: the error state that ``import syllabus.curricula``
sets process-wide (``np.seterr(all='raise')``) is restored right after the import; sampling
returns its distribution as a list (0.7 compares an array with ``[]``, which raises under
NumPy 2); PLR uses a fixed replay schedule and a value-loss strategy, never ``grounded_*``
(they use ``np.NINF``); the thread starts only after the envs and the model exist; Syllabus's
SIGINT handler (which would exit with status 0) is not installed.

Determinism: draws never use NumPy's global generator as the training loop sees it. Learning
progress draws from its own generator, seeded by the training seed; PLR (whose sampler calls
``np.random``) swaps in a generator state of its own, seeded likewise, around each draw. The
thread draws only while an env waits in its reset, and it handles updates in the order they
were sent, so the sequence of tasks depends on the seed alone: two trainings with the same seed
write the same ``episodes.csv`` (tested).

Checkpoints: a run killed mid-run resumes exactly, as a fixed scheme's does (tested for both
samplings: episodes, stages, validations and weights equal the uninterrupted run's). At a
checkpoint (a rollout's start) the thread is idle: every env has taken its task, every update
is handled. There the checkpoint saves the curriculum's state (:meth:`SyllabusCurriculum.state`:
learning progress's sums, averages and generator; PLR's task sampler, rollouts and generator
state; every attribute but the task space, the lock and a function) and each env's episode in
progress (:class:`SyllabusEnv` records its reset: seed, task and the env's generator states,
and its actions). The resume restores the state before the thread starts, builds the sync
wrappers without their first task request, and replays each episode through the task wrapper
directly (:meth:`SyllabusEnv.replay`), with the recorded task, so the replay draws nothing
and sends no update, and puts back the sync wrapper's episode sums. A checkpoint written
before this was saved resumes on fresh tracks with a fresh curriculum, with a warning.
"""

from __future__ import annotations

import atexit
import contextlib
import importlib.util
import sys
import threading
from typing import Any

import gymnasium as gym
import numpy as np

from bocurriculum.curriculum import Curriculum
from bocurriculum.curriculum.sampler import (
    StageSampler,
    capture_rngs,
    register_sampler,
    restore_rngs,
)
from bocurriculum.curriculum.schedule import CurriculumSchedule
from bocurriculum.errors import ConfigError, MissingExtraError

INSTALL = 'pip install -e ".[syllabus]"'
# Episodes between two updates of the learning-progress averages.
LP_UPDATE_EPISODES = 8
LP_KWARGS = {"ema_alpha": 0.1, "p_theta": 0.1, "uniform_prob": 0.25, "save_last": True}
# Prioritized Level Replay's sampler (Syllabus's TaskSampler), with a fixed replay schedule.
PLR_SAMPLER = {"strategy": "value_l1", "replay_schedule": "fixed", "rho": 1.0,
               "score_transform": "rank", "temperature": 0.1, "staleness_coef": 0.1}
# Seconds an env's reset waits for its task before it gives up.
TASK_TIMEOUT_S = 60
# Stream of the curricula's draws, apart from every other use of the training seed.
_STREAM = 0x5C11AB


def require_syllabus(sampling: str | None = None) -> None:
    """Fail fast where Syllabus's extra is not installed (``sampling``: the sampling that needs
    it, for the message).

    Raises:
        MissingExtraError: one line, with the install command.
    """
    missing = [m for m in ("syllabus", "matplotlib", "scipy") if _find(m) is None]
    if missing:
        what = f"sampling {sampling!r}" if sampling else "Syllabus's curricula"
        raise MissingExtraError(
            f"{what} needs Syllabus, an optional extra that is not installed (missing "
            f"{', '.join(missing)}): run {INSTALL} in the repository")


def _find(module: str):
    try:
        return importlib.util.find_spec(module)
    except (ImportError, ValueError):
        return None


def _import() -> dict[str, Any]:
    """Syllabus's pieces, imported lazily; NumPy's error state is restored afterwards."""
    require_syllabus()
    old = np.geterr()
    try:
        import syllabus  # noqa: F401 - fails first where the package is absent
        from syllabus.core import GymnasiumSyncWrapper, TaskWrapper, make_multiprocessing_curriculum
        from syllabus.curricula import CentralPrioritizedLevelReplay, OnlineLearningProgress
        from syllabus.task_space import DiscreteTaskSpace
    except ImportError as err:
        raise MissingExtraError(f"Syllabus cannot be imported ({err}): run {INSTALL} in the "
                                "repository") from err
    finally:
        np.seterr(**old)
    _free_at_exit()
    return {"GymnasiumSyncWrapper": GymnasiumSyncWrapper, "TaskWrapper": TaskWrapper,
            "make_multiprocessing_curriculum": make_multiprocessing_curriculum,
            "CentralPrioritizedLevelReplay": CentralPrioritizedLevelReplay,
            "OnlineLearningProgress": OnlineLearningProgress,
            "DiscreteTaskSpace": DiscreteTaskSpace}


def _free_at_exit() -> None:
    """Free at exit the shared memory that Syllabus's ``GymnasiumEvaluationWrapper`` allocates
    on import (else Python warns of a leaked shared_memory object)."""
    evaluator = sys.modules.get("syllabus.core.evaluator")
    wrapper = getattr(evaluator, "GymnasiumEvaluationWrapper", None)
    shm = getattr(getattr(wrapper, "env_count", None), "shm", None)
    if shm is None or getattr(_free_at_exit, "done", False):
        return
    _free_at_exit.done = True

    def free():
        with contextlib.suppress(Exception):
            shm.close()
            shm.unlink()

    atexit.register(free)


_CLASSES: dict[str, type] = {}


def _classes() -> dict[str, type]:
    """The subclasses of Syllabus's classes (built once, on first use)."""
    if _CLASSES:
        return _CLASSES
    syl = _import()

    class LearningProgress(syl["OnlineLearningProgress"]):
        """Online learning progress fed by episode success (``task_completion``), drawing
        from a generator of its own."""

        def __init__(self, task_space, rng: np.random.Generator, **kwargs):
            super().__init__(task_space, **kwargs)
            # 0.7 keeps the first interval's sums as integers, which would drop fractions.
            self.current_task_success_rates = np.zeros(self.num_tasks, dtype=np.float64)
            self._rng = rng
            self.episode_updates = 0
            self.distribution_updates = 0

        def update_on_episode(self, episode_return, length, task, progress, env_id=None):
            self.current_task_success_rates[int(task)] += float(np.clip(progress, 0.0, 1.0))
            self.current_task_counts[int(task)] += 1
            self.episode_updates += 1
            super().update_on_episode(episode_return, length, task, progress, env_id=env_id)

        def eval_and_update(self):
            self.distribution_updates += 1
            return super().eval_and_update()

        def _sample_distribution(self) -> list[float]:
            return [float(p) for p in super()._sample_distribution()]

        def sample(self, k: int = 1) -> list[int]:
            p = np.asarray(self._sample_distribution())
            return [int(t) for t in self._rng.choice(self.num_tasks, size=k, p=p / p.sum())]

    class PrioritizedLevelReplay(syl["CentralPrioritizedLevelReplay"]):
        """Central PLR fed by hand from PPO's rollouts; its draws (``np.random`` in Syllabus's
        sampler) use a generator state of its own, swapped in around each call."""

        def __init__(self, task_space, np_state, **kwargs):
            super().__init__(task_space, **kwargs)
            self._np_state = np_state
            self._lock = threading.Lock()

        @contextlib.contextmanager
        def _own_rng(self):
            with self._lock:
                outer = np.random.get_state()
                np.random.set_state(self._np_state)
                try:
                    yield
                finally:
                    self._np_state = np.random.get_state()
                    np.random.set_state(outer)

        def sample(self, k: int = 1) -> list[int]:
            with self._own_rng():
                return [int(t) for t in super().sample(k)]

        def update(self, metrics):
            with self._own_rng():
                super().update(metrics)

        def _sample_distribution(self) -> list[float]:
            return [float(p) for p in super()._sample_distribution()]

    class StageTaskWrapper(syl["TaskWrapper"]):
        """Syllabus's task wrapper for the stages: task ``i`` resets the env with
        ``stages[i].params``; the episode's success so far (the env family's
        ``task_completion(info)``, CarRacing's the fraction of tiles visited; 0 without one)
        is its ``task_completion``."""

        def __init__(self, env: gym.Env, curriculum: Curriculum, task_space, completion=None):
            super().__init__(env)
            self.completion = completion
            self.stage_params = [dict(s.params) for s in curriculum.stages]
            self.task_space = task_space
            self.task = 0

        def change_task(self, new_task):
            self.task = int(new_task)

        def reset(self, new_task=None, **kwargs):
            if new_task is not None:
                self.change_task(new_task)
            options = {**self.stage_params[self.task], **(kwargs.pop("options", None) or {})}
            obs, info = self.env.reset(options=options, **kwargs)
            self.task_completion = 0.0
            info.update(task_completion=0.0, task=self.task, stage=self.task)
            return obs, info

        def _task_completion(self, obs, rew, term, trunc, info) -> float:
            return float(self.completion(info)) if self.completion is not None else 0.0

        def step(self, action):
            obs, rew, term, trunc, info = super().step(action)
            info["stage"] = self.task
            if term or trunc:
                info["psi"] = self.stage_params[self.task]
            return obs, rew, term, trunc, info

    _CLASSES.update(LearningProgress=LearningProgress,
                    PrioritizedLevelReplay=PrioritizedLevelReplay,
                    StageTaskWrapper=StageTaskWrapper, **syl)
    return _CLASSES


class SyllabusCurriculum(StageSampler):
    """One training run's Syllabus curriculum, the sampler of Syllabus's samplings
    (:class:`LearningProgressSampler`, :class:`PLRSampler`): the curriculum, its sync wrapper
    and thread, and the env wrappers that draw from it. Build it before the envs (:meth:`wrap`
    each env); its thread starts at the first env reset and stops when an env is closed.

    It brings its own env stack (:class:`SyllabusEnv`), which takes every episode's task from
    the curriculum's thread and keeps the schedule's counters: it has no :meth:`draw`.
    """

    def __init__(self, schedule: CurriculumSchedule, config=None, resumed: int = 0):
        super().__init__(schedule, config, resumed)
        if config is None:
            raise ValueError(f"a {self.name!r} curriculum picks every env's stages from one "
                             "Syllabus curriculum of the run: build its sampler once with the "
                             "run's config (build_sampler(schedule, config)) and pass it to "
                             "make_env")
        require_syllabus(self.name)
        c = _classes()
        self.completion = config.family.task_completion
        self.rng_attrs = tuple(config.family.rng_attrs)
        #: resuming exactly: the curriculum's state comes from a checkpoint and every env
        #: replays its episode in progress, so no env asks for a first task (:meth:`restore`)
        self.resuming = False
        self.n_envs = int(config.train.n_envs)
        self.task_space = c["DiscreteTaskSpace"](len(self.curriculum.stages))
        seq = np.random.SeedSequence([_STREAM, int(schedule.seed), int(resumed)])
        self.unwrapped = self._make(c, seq, config)
        self.sync = c["make_multiprocessing_curriculum"](self.unwrapped, start=False,
                                                         timeout=TASK_TIMEOUT_S)
        self.components = self.sync.components
        self.error: BaseException | None = None
        self._thread: threading.Thread | None = None
        self._stopped = False
        self.tasks_drawn = 0

    def _make(self, c: dict, seq: np.random.SeedSequence, config):
        """The Syllabus curriculum itself, drawing from ``seq``'s stream."""
        raise NotImplementedError

    @classmethod
    def check(cls, family) -> None:
        require_syllabus(cls.name)
        if family.apply == "rebuild":
            raise ConfigError(
                f"sampling {cls.name!r} passes a stage's parameters at reset, and family "
                f"{family.name!r} rebuilds its env for them (apply = 'rebuild')")

    # -- checkpoints
    def state(self) -> dict:
        """``{"syllabus": the curriculum's state, pickled}`` (learning progress's averages
        and generator; PLR's task sampler, rollouts and generator state). Taken at a
        rollout's start, where the thread is idle: every env has its task and every update is
        handled."""
        import pickle
        import types

        u = self.unwrapped
        with getattr(u, "_lock", contextlib.nullcontext()):
            # functions set on the instance (a wrapped method) are code, not state
            return {"syllabus": pickle.dumps(
                {k: v for k, v in vars(u).items() if k not in _NOT_STATE
                 and not isinstance(v, types.FunctionType | types.MethodType)})}

    def restore(self, state) -> bool:
        """Put back what :meth:`state` took, before the envs are built (and the thread
        starts); False where the checkpoint holds none (written before it was saved)."""
        import pickle

        blob = (state or {}).get("syllabus")
        if blob is None:
            return False
        for key, value in pickle.loads(blob).items():
            setattr(self.unwrapped, key, value)
        self.resuming = True
        return True

    # -- the thread
    def start(self) -> None:
        """Start the thread that answers task requests (once; Syllabus's ``start`` without
        its SIGINT handler, which would exit the process with status 0)."""
        if self._thread is not None or self._stopped:
            return
        sync = self.sync
        sync.should_update = True
        self.components.started = True

        def run():
            try:
                sync._update_queues()
            except BaseException as err:  # noqa: BLE001 - reported to the waiting reset
                self.error = err
                with contextlib.suppress(Exception):
                    self.components.put_task({"error": repr(err)})

        self._thread = threading.Thread(name="syllabus-curriculum", target=run, daemon=True)
        sync.update_thread = self._thread
        self._thread.start()

    def stop(self) -> None:
        """Stop the thread and free the queues (idempotent)."""
        if self._stopped:
            return
        self._stopped = True
        self.sync.should_update = False
        self.components.started = False
        if self._thread is not None:
            self._thread.join(timeout=10)
        self.components.close()

    def check_thread(self) -> None:
        """Raise the curriculum thread's error, if it died."""
        if self.error is not None:
            raise RuntimeError(f"the Syllabus curriculum ({self.curriculum.sampling}) failed in "
                               f"its thread: {self.error!r}") from self.error

    # -- envs
    def wrap(self, env: gym.Env, *, rebuild=None, rng_attrs: tuple[str, ...] = (),
             params: dict | None = None) -> gym.Env:
        """The Syllabus env stack around one racing env, which it resets with each task's
        parameters (``rebuild`` and ``params`` unused: :meth:`check` refuses a family that
        rebuilds its env; the env's generators are the family's ``rng_attrs``)."""
        c = _classes()
        task_env = c["StageTaskWrapper"](env, self.curriculum, self.task_space,
                                         self.completion)
        import warnings

        with warnings.catch_warnings():  # buffer 0 (resuming) warns; the replay needs none
            warnings.simplefilter("ignore")
            synced = c["GymnasiumSyncWrapper"](task_env, self.task_space, self.components,
                                               buffer_size=0 if self.resuming else 1,
                                               change_task_on_completion=False)
        return SyllabusEnv(synced, self)

    def distribution(self) -> list[float]:
        """The curriculum's current sampling distribution over the stages."""
        with getattr(self.unwrapped, "_lock", contextlib.nullcontext()):
            return [float(p) for p in self.unwrapped._sample_distribution()]


class SyllabusEnv(gym.Wrapper):
    """The outermost wrapper: starts the curriculum's thread at the first reset, asks for a
    task where a reset follows no finished episode (Syllabus requests one only at an episode's
    end), keeps the run's schedule counters (episodes, timesteps, stage), and adds
    ``info["stage"]`` (the task index)."""

    def __init__(self, env: gym.Env, owner: SyllabusCurriculum):
        super().__init__(env)
        self.owner = owner
        # the sync wrapper asked for this env's first task (not when resuming: no env does)
        self._requested = not owner.resuming
        self._stage = 0
        self._record: dict | None = None
        self._actions: list[np.ndarray] = []

    def reset(self, *, seed=None, options=None):
        owner = self.owner
        owner.check_thread()
        owner.start()
        if not self._requested:
            owner.components.put_update(
                {"update_type": "noop", "metrics": None, "request_sample": True})
        self._requested = False
        rngs = capture_rngs(self.unwrapped, owner.rng_attrs)
        try:
            obs, info = self.env.reset(seed=seed, options=options)
        except Exception:
            owner.check_thread()  # the thread's error, if that is why no task came
            raise
        owner.tasks_drawn += 1
        self._stage = int(info["stage"])
        self._record = {"seed": seed, "options": options, "stage": self._stage, "rng": rngs}
        self._actions = []
        owner.schedule.start_episode(self._stage, owner.logs_changes)
        return obs, info

    def step(self, action):
        self._actions.append(np.array(action, copy=True))
        obs, reward, terminated, truncated, info = self.env.step(action)
        s = self.owner.schedule
        s.timesteps += 1
        if terminated or truncated:
            s.episodes += 1
            self._requested = True  # the sync wrapper asked for the next task
        info["stage"] = self._stage
        return obs, reward, terminated, truncated, info

    def close(self):
        self.owner.stop()
        super().close()

    # -- exact resume (as CurriculumWrapper's)
    def episode_record(self) -> dict:
        """The episode in progress as plain data: its reset (seed, task, the env's generator
        states before it) and every action since."""
        if self._record is None:
            raise RuntimeError("no episode to record: call reset() first")
        return {**self._record, "actions": [a.tolist() for a in self._actions],
                "action_dtype": str(self._actions[0].dtype) if self._actions else "float32"}

    def replay(self, record: dict) -> tuple[np.ndarray, list[float]]:
        """Rebuild the episode of ``record`` in this fresh env stack without asking the
        curriculum for a task (the uninterrupted run drew it before the checkpoint): reset
        the task wrapper with the recorded task, step the recorded actions, and put the sync
        wrapper's episode sums where they were."""
        owner = self.owner
        owner.check_thread()
        owner.start()
        sync, task_env = self.env, self.env.env
        if record["seed"] is None:
            restore_rngs(self.unwrapped, record["rng"], owner.rng_attrs)
        task = int(record["stage"])
        obs, _ = task_env.reset(new_task=task, seed=record["seed"],
                                options=record.get("options"))
        sync._latest_task = task
        sync.task_progress, sync.episode_length, sync.episode_return = 0.0, 0, 0
        dtype = np.dtype(record.get("action_dtype", "float32"))
        self._actions = [np.asarray(a, dtype=dtype) for a in record["actions"]]
        rewards = []
        for a in self._actions:
            obs, reward, terminated, truncated, info = task_env.step(a)
            sync.episode_length += 1
            sync.episode_return += reward
            sync.task_progress = info.get("task_completion", 0.0)
            rewards.append(reward)
            if terminated or truncated:
                raise RuntimeError("a replayed episode ended before its recorded actions did: "
                                   "the env is not deterministic for this record")
        self._stage, self._requested = task, False
        self._record = {k: record[k] for k in ("seed", "options", "stage", "rng")}
        return obs, rewards


def plr_callback(owner: SyllabusCurriculum):
    """An SB3 callback that feeds PLR after every rollout: per step the rewards, dones and
    PPO's value estimates of each env, and the task each step ran on."""
    from stable_baselines3.common.callbacks import BaseCallback

    class PLRFeedback(BaseCallback):
        def __init__(self):
            super().__init__()
            self.tasks: list[list[int]] = []
            self.updates = 0

        def _on_rollout_start(self) -> None:
            self.tasks = []

        def _on_step(self) -> bool:
            self.tasks.append([int(i["stage"]) for i in self.locals["infos"]])
            return True

        def _on_rollout_end(self) -> None:
            buf = self.model.rollout_buffer
            n = len(self.tasks)
            if n != buf.buffer_size:  # a cut-off rollout: not a whole one to score
                return
            last_values = self.locals["values"].detach().cpu().numpy().reshape(-1)
            last_dones = np.asarray(self.locals["dones"], dtype=bool)
            for t in range(n):
                last = t + 1 == n
                owner.unwrapped.update({
                    "value": buf.values[t].copy(),
                    "next_value": last_values if last else buf.values[t + 1].copy(),
                    "rew": buf.rewards[t].copy(),
                    "dones": last_dones if last else buf.episode_starts[t + 1].astype(bool),
                    "tasks": self.tasks[t],
                })
            self.updates += 1

    return PLRFeedback()


#: Attributes of Syllabus's curriculum objects that are not their state (or do not pickle).
_NOT_STATE = frozenset({"task_space", "task_names", "_lock"})


@register_sampler
class LearningProgressSampler(SyllabusCurriculum):
    """``learning-progress``: Syllabus's online learning progress, fed by episode success,
    drawing from a generator of its own."""

    name = "learning-progress"

    def _make(self, c, seq, config):
        return c["LearningProgress"](self.task_space, np.random.default_rng(seq),
                                     update_interval=LP_UPDATE_EPISODES, **LP_KWARGS)


@register_sampler
class PLRSampler(SyllabusCurriculum):
    """``plr``: Syllabus's central Prioritized Level Replay, scored from PPO's rollouts
    (:func:`plr_callback`), its draws on a NumPy generator state of its own."""

    name = "plr"

    def _make(self, c, seq, config):
        state = np.random.RandomState(seq.generate_state(1)[0]).get_state()
        p = config.ppo
        return c["PrioritizedLevelReplay"](
            self.task_space, state, task_sampler_kwargs_dict=dict(PLR_SAMPLER),
            num_steps=int(p.n_steps), num_processes=self.n_envs, gamma=float(p.gamma),
            gae_lambda=float(p.gae_lambda), suppress_usage_warnings=True)

    def callbacks(self) -> list:
        return [plr_callback(self)]  # PLR's scores come from PPO's rollouts
