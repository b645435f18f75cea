"""What the package needs to know about an environment: :class:`EnvFamily`.

A family declares one environment and everything the study does with it: how to make it (a
Gymnasium id or a factory), its curriculum parameters with their ranges and defaults, how a
stage's parameters reach it (``reset`` options, or ``rebuild``: a new env made with them as
constructor arguments at a stage change), its curriculum settings, its evaluation sets, the
per-episode metrics read from the last ``info``, and optional report hooks. Training,
evaluation, the search and the report read only this declaration, so a user's own
environment works by declaring a family (``[env] family = "mypkg.envs:FAMILY"``).

This module imports nothing heavy: declaring a family loads no env.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bocurriculum.curriculum.settings import Setting
from bocurriculum.errors import ConfigError
from bocurriculum.evaluation.sets import EvalSet, SettingSets

#: How a stage's parameters reach the env.
APPLY_MODES = ("reset", "rebuild")
#: Agent steps :meth:`EnvFamily.probe` takes at each point it checks, with seeded actions.
PROBE_STEPS = 20
#: At most this many steps of stage 0's episode to find the metrics in its step infos (one
#: an env reports only at an episode's end needs the whole episode).
PROBE_MAX_STEPS = 5000
#: Column names of the episode logs and results that no parameter or metric may take.
RESERVED = frozenset({"seed", "episode", "timestep", "stage", "return", "length",
                      "episode_return", "psi", "evaluation", "return_mean", "return_std",
                      "episodes"})


@dataclass(frozen=True)
class Param:
    """One curriculum parameter of a family: its name, allowed range and default value."""

    name: str
    low: float
    high: float
    default: float
    description: str = ""

    def check(self, value: Any, where: str) -> float:
        if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(
                value):
            raise ConfigError(f"{where}.{self.name} must be a number in [{self.low}, "
                              f"{self.high}]; got {value!r}")
        if not self.low <= value <= self.high:
            raise ConfigError(f"{where}.{self.name} must be in [{self.low}, {self.high}]; "
                              f"got {value!r}")
        return float(value)


#: Who ends long episodes (``EnvFamily.time_limit``).
TIME_LIMITS = ("package", "own")
#: The key of :meth:`EnvFamily.kwargs` that carries the package's episode limit to
#: :meth:`EnvFamily.make` (never passed to the env).
TIME_LIMIT_KEY = "bocurriculum_time_limit"


@dataclass(frozen=True)
class Metric:
    """A per-episode metric, one column of the episode logs and results.

    Without ``derive`` it is read from the episode's last ``info`` under its ``name``
    (``info[name]``, converted to ``kind``: ``"int"``, ``"float"`` or ``"bool"``);
    :meth:`EnvFamily.probe` checks that the env's step infos give that key. With ``derive``
    (``metrics -> float``, e.g. a ratio) it is computed from the metrics declared before it.
    ``summary`` names its mean in an evaluation summary (default: the metric's name; ``""``:
    not summarized). ``finite_only`` averages it over the episodes where it is finite (a
    ratio that is NaN when its denominator is 0)."""

    name: str
    kind: str = "float"  # "int", "float" or "bool"
    derive: Callable[[Mapping[str, Any]], float] | None = None
    summary: str | None = None
    finite_only: bool = False

    def __post_init__(self):
        if self.kind not in ("int", "float", "bool"):
            raise ConfigError(f"metric {self.name!r}: kind must be 'int', 'float' or 'bool'; "
                              f"got {self.kind!r}")

    @property
    def summary_name(self) -> str:
        return self.name if self.summary is None else self.summary


@dataclass(frozen=True)
class EnvFamily:
    """One environment family; see the module docstring.

    Attributes:
        name: a short name (``carracing``, ``lunar-lander``, ``cartpole-length``).
        params: the curriculum parameters, in the order tables and CSV columns show them.
        settings: the curriculum settings by name (stages, manual changepoints, BO bounds).
        eval_sets: the evaluation sets by name (each a list of parameter points).
        setting_sets: each setting's easy and hard sets and its difficulty levels.
        env_id: the Gymnasium id to make (``gymnasium.make(env_id, **kwargs)``), or
        factory: ``factory(**kwargs) -> env`` instead of an id.
        apply: ``"reset"`` (parameters passed as ``reset(options=params)``) or ``"rebuild"``
            (the env is made anew with the parameters as constructor arguments whenever they
            change; its random generator carries over, so runs stay seeded).
        metrics: per-episode metrics from the last ``info`` and derived ones.
        validation_metrics: summary columns logged at every periodic validation, after the
            return's mean and std.
        env_options: ``EnvConfig -> dict`` of constructor arguments from the ``[env]``
            section (observation type, frame skip, the family's own ``env.options``...);
            default none. Its ``env.options`` holds every one of :attr:`options`, the
            config's value or the default.
        obs_types: the ``env.obs_type`` values the family supports (``pixels``: a CNN
            policy).
        default_setting: the setting a config without ``setting`` takes.
        rng_attrs: private random generators of the unwrapped env besides ``np_random``,
            saved with an episode in progress so that a resumed run replays it exactly.
        report: optional hooks for domain tables and figures (``report.tables(results)``).
        description: one line for ``--help`` and the report.
        presets: the changes this family makes to each shipped preset it adapts
            (``{"smoke": {"setting": ..., "env": {...}}}``); other presets are refused,
            but for quick, benchmark and gate where ``ppo`` and ``budget`` are declared.
        ppo: the family's own PPO settings (``[ppo]`` keys: ``{"n_steps": 1024, ...}``):
            quick, benchmark and gate take them in place of the preset's (CarRacing's),
            the rest at :class:`~bocurriculum.config.PPOConfig`'s defaults; declared with
            ``budget``. Default none: those presets must be named in ``presets``.
        budget: the family's run length and its bookkeeping, ``{"env": {"max_steps": ...,
            "frame_skip": ...}, "train": {"episodes": ..., ...}}`` (those three required),
            merged over quick's, benchmark's and gate's ``[env]`` and ``[train]``, whose
            study design (seeds, trials, warm-up, confirmation, tests) is kept.
        detect_sd: the sd of one seed's paired difference of a run's score, measured in
            the family's own studies: every preset's ``study.detect_sd`` (the power line,
            ``study.detect``). Default none: CarRacing's 100, which the power line says.
        options: the family's own ``[env.options]`` with their defaults (CarRacing's:
            ``{"solid_obstacles": False}``); a config may set each, with a value of its
            default's type, and :attr:`env_options` reads them from ``env.options``.
        task_completion: ``info -> float`` in [0, 1], an episode's success so far, which
            Syllabus's learning progress is fed (0 without one).
        unwrap: strip every Gymnasium wrapper from the env (CarRacing's: it checks its own
            actions and keeps its own time limit).
        renders: ``True`` when the family's env is known to give RGB frames with
            ``render_mode="rgb_array"`` (CarRacing's fast renderer), so a study does not
            probe it; ``False`` when it cannot (a study skips the video); ``None`` (the
            default) probes it before any work (:meth:`probe_render`), and an env that
            cannot render skips the video.
        time_limit: who ends an episode that runs long: ``"package"`` (the default) makes
            every env end after ``env.max_steps // env.frame_skip`` agent steps (Gymnasium's
            ``max_episode_steps`` for an id, its ``TimeLimit`` around a factory's env), the
            nominal episode length that sizes a run's budget; ``"own"``: the env keeps its
            own limit (CarRacing's, which reads ``env.max_steps``; Lunar Lander's 1000
            steps), and a family whose episodes then vary in length should count its
            curricula in timesteps (``train.unit``).
        preload: ``env_config -> module names`` that a study's worker processes import
            once, in the local executor's fork server, before they are forked (the env's
            own module, say): each worker then starts with them loaded. Default none.
    """

    name: str
    params: tuple[Param, ...]
    settings: Mapping[str, Setting]
    eval_sets: Mapping[str, EvalSet]
    setting_sets: Mapping[str, SettingSets]
    env_id: str | None = None
    factory: Callable[..., Any] | None = None
    apply: str = "reset"
    metrics: tuple[Metric, ...] = ()
    validation_metrics: tuple[str, ...] = ()
    env_options: Callable[[Any], dict] | None = None
    obs_types: tuple[str, ...] = ("state",)
    default_setting: str = ""
    rng_attrs: tuple[str, ...] = ()
    report: Any = None
    description: str = ""
    presets: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    task_completion: Callable[[Mapping[str, Any]], float] | None = None
    unwrap: bool = False
    renders: bool | None = None
    preload: Callable[[Any], tuple[str, ...]] | None = None
    time_limit: str = "package"
    ppo: Mapping[str, Any] | None = None
    budget: Mapping[str, Mapping[str, Any]] | None = None
    detect_sd: float | None = None
    options: Mapping[str, Any] = field(default_factory=dict)

    # ----------------------------------------------------------------- validation
    def __post_init__(self):
        where = f"family {self.name!r}"
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError(f"an env family needs a name; got {self.name!r}")
        if (self.env_id is None) == (self.factory is None):
            raise ConfigError(f"{where}: give exactly one of env_id and factory")
        if self.apply not in APPLY_MODES:
            raise ConfigError(f"{where}: apply must be one of {list(APPLY_MODES)}; got "
                              f"{self.apply!r}")
        if self.time_limit not in TIME_LIMITS:
            raise ConfigError(f"{where}: time_limit must be one of {list(TIME_LIMITS)}; got "
                              f"{self.time_limit!r}")
        if self.renders not in (True, False, None):
            raise ConfigError(f"{where}: renders must be true, false or unset (probed); got "
                              f"{self.renders!r}")
        if not self.params:
            raise ConfigError(f"{where}: declares no parameters (params is empty)")
        for key, default in dict(self.options).items():
            if not isinstance(key, str) or not isinstance(default, (bool, int, float, str)):
                raise ConfigError(f"{where}: options maps names to defaults that are "
                                  f"true/false, numbers or strings; got {key!r}: {default!r}")
        names = [p.name for p in self.params]
        if len(set(names)) != len(names):
            raise ConfigError(f"{where}: a parameter is declared twice in {names}")
        reserved = sorted(set(names) & RESERVED)
        if reserved:
            raise ConfigError(f"{where}: parameter names {reserved} are taken by the logs' own "
                              f"columns {sorted(RESERVED)}; rename them")
        for p in self.params:
            if not all(isinstance(v, numbers.Real) and math.isfinite(v)
                       for v in (p.low, p.high, p.default)):
                raise ConfigError(f"{where}: parameter {p.name!r} needs a finite range and "
                                  f"default; got low={p.low!r}, high={p.high!r}, "
                                  f"default={p.default!r}")
            if not p.low <= p.high:
                raise ConfigError(f"{where}: parameter {p.name!r} has an empty range "
                                  f"[{p.low}, {p.high}]")
            if not p.low <= p.default <= p.high:
                raise ConfigError(f"{where}: parameter {p.name!r} has default {p.default} "
                                  f"outside its range [{p.low}, {p.high}]")
        if not self.settings:
            raise ConfigError(f"{where}: declares no curriculum settings")
        for sname, setting in self.settings.items():
            for i, stage in enumerate(setting.stages):
                self.check_params(stage, f"{where}, setting {sname!r}, stage {i}")
            if sname not in self.setting_sets:
                raise ConfigError(f"{where}: setting {sname!r} has no evaluation sets "
                                  "(setting_sets)")
        for ename, eset in self.eval_sets.items():
            if tuple(eset.names) != tuple(names):
                raise ConfigError(f"{where}: evaluation set {ename!r} gives parameters "
                                  f"{list(eset.names)}; the family's are {names}")
            for point in eset.params:
                self.check_params(dict(zip(names, point)), f"{where}, evaluation set {ename!r}")
        for sname, sets in self.setting_sets.items():
            for role, set_name in (("easy", sets.easy), ("hard", sets.hard),
                                   *(("level", b) for b in sets.buckets)):
                if set_name not in self.eval_sets:
                    raise ConfigError(f"{where}: setting {sname!r} names {role} set "
                                      f"{set_name!r}, which is not in eval_sets")
        if (self.ppo is None) != (self.budget is None):
            raise ConfigError(f"{where}: declare ppo and budget together (quick, benchmark and "
                              f"gate take both); got only {'budget' if self.ppo is None else 'ppo'}")
        if self.ppo is not None and not (isinstance(self.ppo, Mapping) and all(
                isinstance(k, str) for k in self.ppo)):
            raise ConfigError(f"{where}: ppo must be a mapping of [ppo] settings, e.g. "
                              f"{{'n_steps': 1024, 'learning_rate': 3e-4}}; got {self.ppo!r}")
        if self.budget is not None:
            if not isinstance(self.budget, Mapping) or set(self.budget) - {"env", "train"} or \
                    not all(isinstance(v, Mapping) for v in self.budget.values()):
                raise ConfigError(f"{where}: budget must map 'env' and 'train' to their "
                                  f"settings, e.g. {{'env': {{'max_steps': 250, 'frame_skip': "
                                  f"1}}, 'train': {{'episodes': 800}}}}; got {self.budget!r}")
            lacks = [f"{s}.{k}" for s, k in (("train", "episodes"), ("env", "max_steps"),
                                            ("env", "frame_skip")) if k not in self.budget.get(s, {})]
            if lacks:
                raise ConfigError(f"{where}: budget must give {', '.join(lacks)} (a run is "
                                  "train.episodes x env.max_steps / env.frame_skip timesteps)")
        if self.detect_sd is not None and (
                isinstance(self.detect_sd, bool) or not isinstance(self.detect_sd, numbers.Real)
                or not (math.isfinite(self.detect_sd) and self.detect_sd > 0)):
            raise ConfigError(f"{where}: detect_sd must be a finite number > 0 (the sd of a "
                              f"seed's paired difference in its studies); got {self.detect_sd!r}")
        if self.default_setting and self.default_setting not in self.settings:
            raise ConfigError(f"{where}: default_setting {self.default_setting!r} is not one of "
                              f"its settings {sorted(self.settings)}")
        metric_names = [m.name for m in self.metrics]
        summaries = {m.summary_name for m in self.metrics if m.summary_name}
        for v in self.validation_metrics:
            if v not in summaries:
                raise ConfigError(f"{where}: validation metric {v!r} is not a summary of its "
                                  f"metrics {sorted(summaries)}")
        if len(set(metric_names)) != len(metric_names):
            raise ConfigError(f"{where}: a metric is declared twice in {metric_names}")
        clash = set(metric_names) & (RESERVED | set(names))
        if clash:
            raise ConfigError(f"{where}: metric names {sorted(clash)} clash with the logs' own "
                              "columns or the parameters; rename them")

    def __reduce_ex__(self, protocol):
        # A family loaded by name pickles as its name (worker processes load it again), so
        # one whose functions are lambdas still crosses to evaluation workers.
        spec = self.__dict__.get("_spec")
        if spec is None:
            return super().__reduce_ex__(protocol)
        return (_load_family, (spec,))

    # ----------------------------------------------------------------- parameters
    @property
    def param_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.params)

    @property
    def defaults(self) -> dict[str, float]:
        return {p.name: float(p.default) for p in self.params}

    def check_params(self, params: Mapping[str, Any], where: str = "psi") -> dict[str, float]:
        """Validate one parameter point: every name known, every value in its range."""
        if not isinstance(params, Mapping) or not params:
            raise ConfigError(f"{where} must be a non-empty mapping of env parameters; got "
                              f"{params!r}")
        known = {p.name: p for p in self.params}
        out = {}
        for name, value in params.items():
            if name not in known:
                raise ConfigError(f"{where}: unknown env parameter {name!r} of family "
                                  f"{self.name!r}; known: {sorted(known)}")
            out[name] = known[name].check(value, where)
        return out

    def check_curriculum(self, curriculum, where: str = "curriculum") -> None:
        """Every stage of ``curriculum`` names this family's parameters, in their ranges."""
        for i, stage in enumerate(curriculum.stages):
            self.check_params(stage.params, f"stage {i} psi" if where == "curriculum"
                              else f"{where} stage {i} psi")

    def probe(self, stages, env_kwargs: Mapping | None = None, seed: int = 0,
              warn: Callable[[str], None] | None = None) -> list[str]:
        """Make and reset the env at each of ``stages`` (parameter points) and step it a few
        times before any training (in under a second for the built-in families).

        Fails in one line (:class:`ConfigError`) naming the stage and what is wrong where the
        env fails to build, reset or step, returns a non-finite observation, changes its
        observation or action space between stages, or where a metric read from ``info``
        (:class:`Metric` without ``derive``) is in none of the step infos of stage 0's
        episode (stepped with seeded actions until every such metric has been seen, or to
        the episode's end; at most :data:`PROBE_MAX_STEPS` steps, after which a metric not
        yet seen is warned about instead).

        Warns, without failing, about each parameter whose values change nothing the env
        gives: made and reset with the same ``seed`` and stepped with the same seeded
        actions for :data:`PROBE_STEPS` steps at two of its values (its declared ``low``
        and ``high``, or, where the env fails at one of them, the lowest and highest of the
        stages; the other parameters at their defaults), the observations, rewards and
        ``info`` values (those keyed by a parameter's name aside: they may only echo it) all
        agree. Such a parameter is most likely not read by the env.

        ``warn(line)`` is given each warning (default: printed as ``warning: ...`` to
        stderr, as the package's other warnings outside a study's progress lines); the
        lines are also returned."""
        spaces = None
        lines: list[str] = []
        for i, params in enumerate(stages):
            params = self.check_params(params, f"family {self.name!r}, stage {i}")
            where = f"family {self.name!r}, stage {i} {params}"
            try:
                env, obs = self.open(params, env_kwargs, seed=seed)
            except Exception as err:  # noqa: BLE001 - any failure of the user's env
                raise ConfigError(f"{where}: the env failed to build or reset: "
                                  f"{type(err).__name__}: {err}") from None
            try:
                arr = np.asarray(obs)
                if arr.dtype.kind in "fc" and not np.all(np.isfinite(arr)):
                    raise ConfigError(f"{where}: reset returned a non-finite observation")
                now = (env.observation_space, env.action_space)
                if spaces is not None and now != spaces:
                    raise ConfigError(f"{where}: observation or action space {now} differs "
                                      f"from stage 0's {spaces}; every stage must keep them")
                spaces = now
                if i == 0:
                    lines += self._probe_metrics(env, where, seed)
            finally:
                env.close()
        lines += self._probe_params(stages, env_kwargs, seed)
        for line in lines:
            (warn or _warn_stderr)(line)
        return lines

    def _probe_metrics(self, env, where: str, seed: int) -> list[str]:
        """``env`` (just reset) steps, and every metric read from ``info`` is a key of a
        step info of its episode: stepped with seeded actions until each has been seen (one
        step where the family has none), to the episode's end at most (and at most
        :data:`PROBE_MAX_STEPS` steps), so that a metric the env reports only at an
        episode's end passes. A ConfigError naming the missing ones and the keys the env
        gave otherwise; a warning (returned) where the episode had not ended."""
        wanted = [m.name for m in self.metrics if m.derive is None]
        actions = _seeded_actions(env.action_space, seed)
        keys: set = set()
        ended = False
        steps = 0
        while steps < PROBE_MAX_STEPS:
            _, _, terminated, truncated, info = _step(env, next(actions), where)
            steps += 1
            keys.update(info)
            if terminated or truncated:
                ended = True
                break
            if all(n in keys for n in wanted):
                break
        missing = [n for n in wanted if n not in keys]
        if not missing:
            return []
        what = (f"metric{'s' if len(missing) > 1 else ''} {', '.join(map(repr, missing))} "
                f"{'are' if len(missing) > 1 else 'is'} in no info the env gave over")
        given = f"(its info keys: {sorted(map(str, keys))})"
        if not ended:  # it may still come at the episode's end: said, not refused
            return [(f"{where}: {what} the first {steps} steps of an episode that had not "
                     f"ended {given}; a metric without derive is read as info[name] at each "
                     "episode's end")]
        raise ConfigError(f"{where}: {what} its {steps}-step episode {given}; a metric "
                          "without derive is read as info[name] at each episode's end: fix "
                          "its name, or have the env report it")

    def _probe_params(self, stages, env_kwargs: Mapping | None, seed: int) -> list[str]:
        """The probe's warnings about parameters that change nothing (see :meth:`probe`)."""
        stages = [dict(s) for s in stages]
        how = ("apply = 'reset' passes it as reset(options=...)" if self.apply == "reset"
               else "apply = 'rebuild' passes it as a constructor argument")
        lines = []
        for p in self.params:
            # its declared range's ends, the widest contrast; where the env fails at one,
            # the lowest and highest of the stages, which have just built and reset
            seen = sorted({float(s[p.name]) for s in stages if p.name in s})
            pairs = [(float(p.low), float(p.high))]
            if len(seen) > 1 and (seen[0], seen[-1]) != pairs[0]:
                pairs.append((seen[0], seen[-1]))
            failed = None
            for a, b in pairs:
                if a == b:  # a parameter with a one-point range has nothing to change
                    break
                runs = []
                for v in (a, b):
                    try:
                        runs.append(self._probe_run({**self.defaults, p.name: v}, env_kwargs,
                                                    seed))
                    except Exception as err:  # noqa: BLE001 - any failure of the user's env
                        failed = failed or f"{v}: {type(err).__name__}: {err}"
                        break
                if len(runs) < 2:
                    continue
                failed = None
                if _same_run(*runs):
                    lines.append(
                        f"family {self.name!r}: parameter {p.name!r} changed neither "
                        f"observations, rewards nor info over {len(runs[0]) - 1} seeded steps "
                        f"at {a} and {b}: does the env read it ({how})?")
                break
            if failed:
                lines.append(f"family {self.name!r}: could not check that parameter "
                             f"{p.name!r} reaches the env: at {p.name} = {failed} (the "
                             "others at their defaults)")
        return lines

    def _probe_run(self, params: Mapping[str, float], env_kwargs: Mapping | None,
                   seed: int) -> list:
        """What the env gives at ``params``, reset with ``seed`` and stepped with the seeded
        actions for :data:`PROBE_STEPS` steps (or to its episode's end): one entry per
        reset and step, ``(observation, reward, terminated, truncated, info)`` flattened to
        comparable values, the info values keyed by a parameter's name left out."""
        skip = set(self.param_names)
        env, obs = self.open(params, env_kwargs, seed=seed)
        try:
            out = [(_flat(obs), 0.0, False, False, ())]
            actions = _seeded_actions(env.action_space, seed)
            for _ in range(PROBE_STEPS):
                obs, reward, terminated, truncated, info = env.step(next(actions))
                out.append((_flat(obs), float(reward), bool(terminated), bool(truncated),
                            _flat({k: v for k, v in info.items() if k not in skip})))
                if terminated or truncated:
                    break
        finally:
            env.close()
        return out

    def probe_render(self, params: Mapping[str, float], env_kwargs: Mapping | None = None,
                     seed: int = 0) -> str | None:
        """Why the env cannot give the study's video, or None when it can: made with
        ``render_mode="rgb_array"`` at ``params``, reset with ``seed`` and rendered once, it
        must return an RGB frame (an array of shape ``(H, W, 3)``)."""
        from bocurriculum.evaluation.video import quiet_sdl

        quiet_sdl()  # no sound device, and no SDL complaint about XDG_RUNTIME_DIR
        try:
            env, _ = self.open(self.check_params(params, f"family {self.name!r}"), env_kwargs,
                               seed=seed, render_mode="rgb_array")
        except Exception as err:  # noqa: BLE001 - any failure of the user's env
            return (f"family {self.name!r}'s env does not build with render_mode='rgb_array' "
                    f"({type(err).__name__}: {err})")
        try:
            frame = env.render()
        except Exception as err:  # noqa: BLE001
            return f"family {self.name!r}'s env failed to render ({type(err).__name__}: {err})"
        finally:
            env.close()
        shape = None if frame is None else np.shape(frame)
        if shape is None or len(shape) != 3 or shape[2] != 3:
            return (f"family {self.name!r}'s env rendered {shape if shape else 'nothing'} "
                    "with render_mode='rgb_array', not an RGB frame of shape (H, W, 3)")
        return None

    def full_params(self, params: Mapping[str, float]) -> dict[str, float]:
        """``params`` completed with the defaults of the parameters it leaves out."""
        return {**self.defaults, **dict(params)}

    # ----------------------------------------------------------------- settings and sets
    def setting(self, name: str) -> Setting:
        if name not in self.settings:
            raise ConfigError(f"setting must be one of {sorted(self.settings)} (family "
                              f"{self.name!r}); got {name!r}")
        return self.settings[name]

    def eval_set(self, name: str) -> EvalSet:
        if name not in self.eval_sets:
            raise ConfigError(f"evaluation set must be one of {sorted(self.eval_sets)} (family "
                              f"{self.name!r}); got {name!r}")
        return self.eval_sets[name]

    def sets_of(self, setting: str) -> SettingSets:
        self.setting(setting)
        return self.setting_sets[setting]

    # ----------------------------------------------------------------- environments
    def kwargs(self, env_config) -> dict:
        """The constructor arguments the ``[env]`` section gives this family, and, where the
        package keeps the time (``time_limit = "package"``), the episode limit that
        :meth:`make` applies."""
        if self.env_options is None:
            out = {}
        else:
            full = env_config
            if dataclasses.is_dataclass(env_config) and hasattr(env_config, "options"):
                full = dataclasses.replace(
                    env_config, options={**self.options, **dict(env_config.options or {})})
            out = dict(self.env_options(full))
        if self.time_limit == "package":
            out[TIME_LIMIT_KEY] = self.episode_steps(env_config)
        return out

    def check_options(self, given: Mapping[str, Any]) -> None:
        """``env.options`` of a config: each one of :attr:`options`, of its default's type.

        Raises:
            ConfigError: naming the option, the rule and the value.
        """
        for key, value in given.items():
            if key not in self.options:
                raise ConfigError(
                    f"env.options.{key}: family {self.name!r} has no option {key!r}; its "
                    f"options: {sorted(self.options) or 'none'}")
            default = self.options[key]
            kind = type(default)
            if kind is bool:
                ok = isinstance(value, bool)
            elif kind in (int, float):
                ok = isinstance(value, (int, float)) and not isinstance(value, bool)
            else:
                ok = isinstance(value, kind)
            if not ok:
                raise ConfigError(f"env.options.{key} must be of the type of its default "
                                  f"{default!r} ({kind.__name__}); got {value!r}")

    def episode_steps(self, env_config) -> int:
        """The nominal episode length in agent steps: ``env.max_steps // env.frame_skip``
        (where ``time_limit = "package"``, no episode is longer)."""
        return max(1, env_config.max_steps // env_config.frame_skip)

    def make(self, params: Mapping[str, float] | None = None, env_kwargs: Mapping | None = None,
             render_mode: str | None = None):
        """A new env with ``env_kwargs``; for a ``rebuild`` family also with ``params``
        (completed with the defaults) as constructor arguments. A ``reset`` family gets its
        parameters at each reset instead. A Gymnasium id is made without the passive env
        checker; a factory's env is used as it returns it, and ``unwrap`` strips every
        wrapper. Where the package keeps the time (``time_limit``), ``env_kwargs`` from
        :meth:`kwargs` carry the episode limit: an id is made with it as its
        ``max_episode_steps``, any other env wrapped in Gymnasium's ``TimeLimit``."""
        kwargs = dict(env_kwargs or {})
        limit = kwargs.pop(TIME_LIMIT_KEY, None)
        if self.apply == "rebuild":
            kwargs.update(self.full_params(params or {}))
        if render_mode is not None:
            kwargs["render_mode"] = render_mode
        import gymnasium as gym

        if self.factory is not None:
            env = self.factory(**kwargs)
        else:
            if limit is not None:
                kwargs["max_episode_steps"] = limit  # replaces the id's registered limit
            env = gym.make(self.env_id, disable_env_checker=True, **kwargs)
        env = env.unwrapped if self.unwrap else env
        if limit is not None and (self.factory is not None or self.unwrap):
            env = gym.wrappers.TimeLimit(env, max_episode_steps=limit)
        return env

    def open(self, params: Mapping[str, float], env_kwargs: Mapping | None = None, *,
             seed: int | None = None, render_mode: str | None = None):
        """A new env at ``params``, reset with ``seed``: ``(env, obs)``. The parameters reach
        it as this family's ``apply`` says (constructor arguments, or reset options)."""
        rebuild = self.apply == "rebuild"
        env = self.make(params if rebuild else None, env_kwargs, render_mode)
        obs, _ = env.reset(seed=seed, options=None if rebuild else dict(params))
        return env, obs

    def report_hook(self):
        """The family's report hook, or None: an object with ``title``, ``tables(
        eval_summary, setting) -> [Table]`` (in place of the generic results table),
        ``figures(add, setting, track_seeds)``, ``ordering(diffs, set_name) -> (heading,
        paragraph)`` and the words of :data:`bocurriculum.report.labels.GENERIC_WORDS`
        (a paper's reference, its curricula's columns, the parameters' symbols...), each
        optional; ``report`` may name it as ``"module:ATTR"``, loaded when a report is
        built."""
        hook = self.report
        if isinstance(hook, str):
            from bocurriculum.utils import load_object

            hook = load_object(f"family {self.name!r}'s report", hook)
        return hook

    # ----------------------------------------------------------------- metrics
    def episode_metrics(self, info: Mapping[str, Any]) -> dict[str, Any]:
        """The per-episode metrics of an episode whose last ``info`` is ``info``."""
        out: dict[str, Any] = {}
        for m in self.metrics:
            if m.derive is not None:
                out[m.name] = float(m.derive(out))
                continue
            if m.name not in info:
                raise KeyError(f"family {self.name!r}: the env's last info has no {m.name!r} "
                               f"(it has {sorted(info)}); declare only metrics the env reports")
            out[m.name] = _as_kind(info[m.name], m.kind)
        return out

    def summarize_metrics(self, rows: list[Mapping[str, Any]]) -> dict[str, float]:
        """The summary columns of the metrics over episodes (``rows``: their metrics)."""
        out = {}
        for m in self.metrics:
            if not m.summary_name:
                continue
            vals = [float(r[m.name]) for r in rows]
            if m.finite_only:
                vals = [v for v in vals if math.isfinite(v)]
            out[m.summary_name] = float(np.mean(vals)) if vals else math.nan
        return out

    def score_metric(self, score: str) -> str | None:
        """The per-episode metric behind ``study.score``: None for ``"return"``, else the
        name of the metric whose summary column is ``score`` (a metric averaged over every
        episode: one that is summarized and not ``finite_only``).

        Raises:
            ConfigError: if no such metric is declared, naming the ones that can score.
        """
        if score == "return":
            return None
        for m in self.metrics:
            if m.summary_name == score and not m.finite_only:
                return m.name
        allowed = ["return", *(m.summary_name for m in self.metrics
                               if m.summary_name and not m.finite_only)]
        hint = ""
        if any(m.summary_name == score for m in self.metrics):
            hint = (" (that metric is finite_only: its mean skips episodes, so it cannot "
                    "score a run)")
        raise ConfigError(f"study.score must be one of {allowed} (the return or a metric of "
                          f"family {self.name!r} averaged over every episode); got "
                          f"{score!r}{hint}")

    def metric_kinds(self) -> dict[str, str]:
        return {m.name: ("float" if m.derive is not None else m.kind) for m in self.metrics}


def _warn_stderr(line: str) -> None:
    import sys

    print(f"warning: {line}", file=sys.stderr, flush=True)


def _seeded_actions(space, seed: int):
    """An endless stream of actions of ``space``, the same for the same space and seed
    (drawn from a copy, so that the env's own space keeps its generator)."""
    import copy

    space = copy.deepcopy(space)
    space.seed(seed)
    while True:
        yield space.sample()


def _step(env, action, where: str):
    try:
        return env.step(action)
    except Exception as err:  # noqa: BLE001 - any failure of the user's env
        raise ConfigError(f"{where}: the env failed to step: {type(err).__name__}: "
                          f"{err}") from None


def _flat(value: Any, prefix: str = "") -> tuple:
    """``value`` (an observation or an info: arrays, numbers, dicts, tuples of them) as a
    tuple of ``(path, leaf)`` pairs, each leaf a NumPy array or another comparable value."""
    if isinstance(value, Mapping):
        return tuple(pair for k in sorted(value, key=str)
                     for pair in _flat(value[k], f"{prefix}/{k}"))
    if isinstance(value, (tuple, list)):
        return tuple(pair for i, v in enumerate(value) for pair in _flat(v, f"{prefix}/{i}"))
    if isinstance(value, (str, bytes)) or value is None:
        return ((prefix, value),)
    try:
        arr = np.asarray(value)
    except Exception:  # noqa: BLE001 - something that is no array: not compared
        return ()
    return ((prefix, arr),) if arr.dtype.kind in "biufc" else ()


def _same_leaf(a: Any, b: Any) -> bool:
    if isinstance(a, np.ndarray) and isinstance(b, np.ndarray):
        return a.shape == b.shape and bool(np.allclose(a, b, equal_nan=True))
    return type(a) is type(b) and a == b


def _same_run(a: list, b: list) -> bool:
    """Two :meth:`EnvFamily._probe_run` records agree: as many steps, and at each the same
    observation, reward, episode end and info (numbers compared with ``np.allclose``)."""
    if len(a) != len(b):
        return False
    for (obs_a, r_a, term_a, trunc_a, info_a), (obs_b, r_b, term_b, trunc_b, info_b) in zip(
            a, b):
        if (term_a, trunc_a) != (term_b, trunc_b) or not np.isclose(r_a, r_b, equal_nan=True):
            return False
        for flat_a, flat_b in ((obs_a, obs_b), (info_a, info_b)):
            if [k for k, _ in flat_a] != [k for k, _ in flat_b]:
                return False
            if not all(_same_leaf(x, y) for (_, x), (_, y) in zip(flat_a, flat_b)):
                return False
    return True


def _as_kind(value: Any, kind: str):
    if kind == "bool":
        return bool(value)
    if kind == "int":
        return int(value)
    return float(value)


def _load_family(spec: str) -> EnvFamily:
    from bocurriculum.families import get_family

    return get_family(spec)
