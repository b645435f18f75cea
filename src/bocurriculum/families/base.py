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


@dataclass(frozen=True)
class Metric:
    """A per-episode metric read from the episode's last ``info`` (``key``), or derived from
    the episode's other metrics (``derive``: ``metrics -> float``, e.g. a ratio); ``summary``
    names its mean in an evaluation summary (default: the metric's name; ``""``: not
    summarized). ``finite_only`` averages it over the episodes where it is finite (a ratio
    that is NaN when its denominator is 0)."""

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
            section (observation type, frame skip...); default none.
        obs_types: the ``env.obs_type`` values the family supports (``pixels``: a CNN
            policy).
        default_setting: the setting a config without ``setting`` takes.
        rng_attrs: private random generators of the unwrapped env besides ``np_random``,
            saved with an episode in progress so that a resumed run replays it exactly.
        report: optional hooks for domain tables and figures (``report.tables(results)``).
        description: one line for ``--help`` and the report.
        presets: the changes this family makes to each shipped preset it adapts
            (``{"smoke": {"setting": ..., "env": {...}}}``); other presets are refused.
        task_completion: ``info -> float`` in [0, 1], an episode's success so far, which
            Syllabus's learning progress is fed (0 without one).
        unwrap: strip every Gymnasium wrapper from the env (CarRacing's: it checks its own
            actions and keeps its own time limit).
        renders: ``True`` when the family's env is known to give RGB frames with
            ``render_mode="rgb_array"`` (CarRacing's fast renderer), so a study does not
            probe it; ``False`` when it cannot (a study skips the video); ``None`` (the
            default) probes it before any work (:meth:`probe_render`), and an env that
            cannot render skips the video.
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
        if self.renders not in (True, False, None):
            raise ConfigError(f"{where}: renders must be true, false or unset (probed); got "
                              f"{self.renders!r}")
        if not self.params:
            raise ConfigError(f"{where}: declares no parameters (params is empty)")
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

    def probe(self, stages, env_kwargs: Mapping | None = None, seed: int = 0) -> None:
        """Make and reset the env at each of ``stages`` (parameter points) before any
        training: an env that fails to build or reset, returns a non-finite observation or
        one outside its space, or whose observation or action space changes between stages
        fails here, in one line naming the stage and what is wrong."""
        spaces = None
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
            finally:
                env.close()

    def probe_render(self, params: Mapping[str, float], env_kwargs: Mapping | None = None,
                     seed: int = 0) -> str | None:
        """Why the env cannot give the study's video, or None when it can: made with
        ``render_mode="rgb_array"`` at ``params``, reset with ``seed`` and rendered once, it
        must return an RGB frame (an array of shape ``(H, W, 3)``)."""
        import os

        os.environ.setdefault("SDL_AUDIODRIVER", "dummy")  # pygame-rendered envs need no sound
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
        """The constructor arguments the ``[env]`` section gives this family."""
        return dict(self.env_options(env_config)) if self.env_options else {}

    def make(self, params: Mapping[str, float] | None = None, env_kwargs: Mapping | None = None,
             render_mode: str | None = None):
        """A new env with ``env_kwargs``; for a ``rebuild`` family also with ``params``
        (completed with the defaults) as constructor arguments. A ``reset`` family gets its
        parameters at each reset instead. A Gymnasium id is made without the passive env
        checker, keeping its time limit; a factory's env is used as it returns it, and
        ``unwrap`` strips every wrapper."""
        kwargs = dict(env_kwargs or {})
        if self.apply == "rebuild":
            kwargs.update(self.full_params(params or {}))
        if render_mode is not None:
            kwargs["render_mode"] = render_mode
        if self.factory is not None:
            env = self.factory(**kwargs)
        else:
            import gymnasium as gym

            env = gym.make(self.env_id, disable_env_checker=True, **kwargs)
        return env.unwrapped if self.unwrap else env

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
        eval_summary, setting) -> [Table]`` (in place of the generic results table) and
        ``figures(add, setting, track_seeds)``, each optional; ``report`` may name it as
        ``"module:ATTR"``, loaded when a report is built."""
        hook = self.report
        if isinstance(hook, str):
            import importlib

            module, _, attr = hook.partition(":")
            hook = getattr(importlib.import_module(module), attr)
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

    def metric_kinds(self) -> dict[str, str]:
        return {m.name: ("float" if m.derive is not None else m.kind) for m in self.metrics}


def _as_kind(value: Any, kind: str):
    if kind == "bool":
        return bool(value)
    if kind == "int":
        return int(value)
    return float(value)


def _load_family(spec: str) -> EnvFamily:
    from bocurriculum.families import get_family

    return get_family(spec)
