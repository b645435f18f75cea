"""What a curriculum is: stages of environment parameters and the changepoints between them.

A curriculum ``[(0, psi_0), (t_1, psi_1), ..., (t_k, psi_k)]`` trains on ``psi_i`` from
changepoint ``t_i`` until ``t_{i+1}``. Changepoints count training episodes (summed over all
parallel environments) or, with ``unit="timesteps"``, agent timesteps. An episode that starts
once ``t_i`` episodes have finished uses ``psi_i``: with ``t_1 = 198`` episodes ``0..197`` use
``psi_0`` and episode ``198`` is the first on ``psi_1`` (the paper's Table II reads the same).
"""

from __future__ import annotations

import json
import math
import numbers
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

import itertools

from bocurriculum.curriculum.sampler import sampling_names
from bocurriculum.errors import ConfigError

UNITS = ("episodes", "timesteps")


def _integer(value: Any, what: str) -> int:
    """``value`` as an int if it is a whole number (an integer, or an integral float such as
    ``198.0``); never a bool."""
    if isinstance(value, numbers.Integral) and not isinstance(value, bool):
        return int(value)
    if isinstance(value, float) and math.isfinite(value) and value.is_integer():
        return int(value)
    raise ConfigError(f"{what} must be an integer; got {value!r}")


def check_params(params: Mapping[str, Any], where: str = "psi") -> dict[str, float]:
    """Validate one set of environment parameters ``psi``: names, each a finite number. Which
    names and ranges an env takes is its family's to check
    (:meth:`bocurriculum.families.EnvFamily.check_params`)."""
    if not isinstance(params, Mapping) or not params:
        raise ConfigError(f"{where} must be a non-empty mapping of env parameters; got {params!r}")
    out = {}
    for name, value in params.items():
        if not isinstance(name, str) or not name:
            raise ConfigError(f"{where}: parameter names must be strings; got {name!r}")
        if (isinstance(value, bool) or not isinstance(value, numbers.Real)
                or not math.isfinite(value)):
            raise ConfigError(f"{where}.{name} must be a finite number; got {value!r}")
        out[name] = float(value)
    return out


@dataclass(frozen=True)
class Stage:
    """One stage: ``params`` (``psi``) from ``start`` (episodes or timesteps) on."""

    start: int
    params: Mapping[str, float]


@dataclass(frozen=True)
class Curriculum:
    """An ordered list of stages, validated on construction.

    Attributes:
        stages: the stages; the first starts at 0, starts are whole numbers that strictly
            increase and stay below ``budget``; every stage sets the same env parameters, each
            a finite number (its env family checks names and ranges).
        budget: the length of training in ``unit`` (for episodes: the nominal episode count),
            a positive whole number.
        unit: ``"episodes"`` (default) or ``"timesteps"``.
        sampling: how each episode's stage is chosen, a sampler's name (built in or
            registered: :mod:`bocurriculum.curriculum.sampler`); the default ``"sequence"``
            follows the changepoints, the others draw a stage (or a point of the stages' box)
            for every episode and need every stage to start at 0.

    Raises:
        ConfigError (a ``ValueError``): on construction (and in :meth:`from_dict`,
            :meth:`load`), naming the field that breaks a rule, the rule and the value.
    """

    stages: tuple[Stage, ...]
    budget: int
    unit: str = "episodes"
    sampling: str = "sequence"

    @property
    def is_sequence(self) -> bool:
        """Whether the stages follow one another at their changepoints (``sampling =
        "sequence"``), rather than being drawn per episode from the start."""
        return self.sampling == "sequence"

    def __post_init__(self):
        if self.unit not in UNITS:
            raise ConfigError(f"unit must be one of {UNITS}; got {self.unit!r}")
        if self.sampling not in sampling_names():  # the built-in and registered samplers
            raise ConfigError(f"sampling must be one of {sampling_names()}; got "
                              f"{self.sampling!r}")
        if (isinstance(self.budget, bool) or not isinstance(self.budget, numbers.Integral)
                or self.budget < 1):
            raise ConfigError(f"budget must be a positive integer; got {self.budget!r}")
        object.__setattr__(self, "budget", int(self.budget))
        if isinstance(self.stages, (str, bytes, Mapping)) or not isinstance(
                self.stages, Sequence) or not self.stages:
            raise ConfigError(f"a curriculum needs a non-empty sequence of stages; got "
                              f"{self.stages!r}")
        for i, s in enumerate(self.stages):
            if not isinstance(s, Stage):
                raise ConfigError(f"stage {i} must be a Stage(start, params); got {s!r}")
        stages = tuple(
            Stage(_integer(s.start, f"stage {i} start"), check_params(s.params, f"stage {i} psi"))
            for i, s in enumerate(self.stages)
        )
        object.__setattr__(self, "stages", stages)
        starts = [s.start for s in stages]
        if not self.is_sequence:
            if any(starts):
                raise ConfigError(
                    f"with sampling {self.sampling!r} every stage is drawn from episode 0 on, "
                    f"so every start must be 0; got starts {starts}")
            if len({tuple(sorted(s.params.items())) for s in stages}) != len(stages):
                raise ConfigError(f"sampling {self.sampling!r} needs distinct stages")
        elif starts[0] != 0:
            raise ConfigError(f"the first stage must start at 0; got {starts[0]}")
        cps = starts[1:]
        if self.is_sequence and (
                any(b <= a for a, b in itertools.pairwise(starts))
                or (cps and cps[-1] >= self.budget)):
            raise ConfigError(
                f"changepoints must be strictly increasing within (0, {self.budget}); got {cps}"
            )
        keys = {frozenset(s.params) for s in stages}
        if len(keys) != 1:
            raise ConfigError("every stage must set the same env parameters")

    @classmethod
    def from_changepoints(
        cls,
        changepoints: Sequence[int],
        params: Sequence[Mapping[str, float]],
        budget: int,
        unit: str = "episodes",
    ) -> Curriculum:
        """Build from ``k`` changepoints and ``k + 1`` parameter sets."""
        if len(params) != len(changepoints) + 1:
            raise ConfigError(
                f"{len(changepoints)} changepoints need {len(changepoints) + 1} parameter sets; "
                f"got {len(params)}"
            )
        for c in changepoints:
            if isinstance(c, bool) or not float(c).is_integer():
                raise ConfigError(f"changepoints must be integers; got {list(changepoints)}")
        starts = [0, *(int(c) for c in changepoints)]
        return cls(tuple(Stage(s, dict(p)) for s, p in zip(starts, params)), budget, unit)

    @classmethod
    def constant(cls, params: Mapping[str, float], budget: int) -> Curriculum:
        """A single-stage curriculum (training on a fixed ``psi``)."""
        return cls((Stage(0, dict(params)),), budget)

    @classmethod
    def drawn(cls, params: Sequence[Mapping[str, float]], budget: int, sampling: str
              ) -> Curriculum:
        """Stages drawn per episode by ``sampling`` (not ``"sequence"``), all from episode 0."""
        if sampling == "sequence":
            raise ConfigError("Curriculum.drawn is for per-episode sampling; use "
                              "from_changepoints for a sequence")
        return cls(tuple(Stage(0, dict(p)) for p in params), budget, sampling=sampling)

    @property
    def changepoints(self) -> list[int]:
        return [] if not self.is_sequence else [s.start for s in self.stages[1:]]

    def box(self) -> dict[str, tuple[float, float]]:
        """Each parameter's smallest and largest value over the stages."""
        keys = list(self.stages[0].params)
        return {k: (min(s.params[k] for s in self.stages), max(s.params[k] for s in self.stages))
                for k in keys}

    def stage_index(self, count: int) -> int:
        """Index of the stage in force once ``count`` episodes (or timesteps) are done (for
        per-episode sampling: 0, the stage its envs are built with)."""
        index = 0
        for i, stage in enumerate(self.stages):
            if count >= stage.start:
                index = i
        return index

    def params_at(self, count: int) -> dict[str, float]:
        return dict(self.stages[self.stage_index(count)].params)

    def scaled(self, budget: int) -> Curriculum:
        """The same curriculum with changepoints scaled to a new budget (rounded)."""
        if not self.is_sequence:
            return Curriculum(self.stages, budget, self.unit, self.sampling)
        starts = [0] + [round(s.start * budget / self.budget) for s in self.stages[1:]]
        return Curriculum(
            tuple(Stage(s, st.params) for s, st in zip(starts, self.stages)), budget, self.unit
        )

    def in_timesteps(self, timesteps: int) -> Curriculum:
        """This episode curriculum counted in agent timesteps instead, for a run of
        ``timesteps``: a changepoint at nominal episode ``t`` of ``budget`` becomes timestep
        ``round(t * timesteps / budget)``, so that each stage keeps its share of the run
        however long the episodes are. A timestep curriculum is returned as it is."""
        if self.unit == "timesteps":
            return self
        scaled = self.scaled(int(timesteps))
        return Curriculum(scaled.stages, scaled.budget, "timesteps", self.sampling)

    # ----------------------------------------------------------------- serialisation
    def to_dict(self) -> dict[str, Any]:
        out = {
            "unit": self.unit,
            "budget": self.budget,
            "stages": [{"start": s.start, "params": dict(s.params)} for s in self.stages],
        }
        if not self.is_sequence:  # absent for sequences: their files are unchanged
            out["sampling"] = self.sampling
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Curriculum:
        """The inverse of :meth:`to_dict`: ``{unit, budget, stages: [{start, params}],
        sampling}`` (``unit`` and ``sampling`` optional). Raises ``ConfigError`` naming the key
        that is missing, unknown or wrong."""
        if not isinstance(data, Mapping) or "budget" not in data or "stages" not in data:
            raise ConfigError(
                f"a curriculum needs 'budget' and 'stages' [{{start, params}}]; got {data!r}"
            )
        unknown = set(data) - {"unit", "budget", "stages", "sampling"}
        if unknown:
            raise ConfigError(f"unknown curriculum key(s) {sorted(map(str, unknown))}; known: "
                              f"['budget', 'sampling', 'stages', 'unit']")
        raw = data["stages"]
        if isinstance(raw, (str, bytes, Mapping)) or not isinstance(raw, Sequence):
            raise ConfigError(f"stages must be a list of {{start, params}}; got {raw!r}")
        stages = []
        for i, s in enumerate(raw):
            if not isinstance(s, Mapping) or set(s) != {"start", "params"}:
                raise ConfigError(f"stage {i} must have exactly the keys 'start' and 'params'; "
                                  f"got {s!r}")
            stages.append(Stage(_integer(s["start"], f"stage {i} start"), s["params"]))
        budget = data["budget"]
        if not isinstance(budget, bool) and isinstance(budget, float):
            budget = _integer(budget, "budget")
        return cls(tuple(stages), budget, data.get("unit", "episodes"),
                   data.get("sampling", "sequence"))

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2)

    def save(self, path: str | Path) -> None:
        path = Path(path)
        if path.suffix == ".toml":
            import tomli_w

            path.write_text(tomli_w.dumps(self.to_dict()))
        else:
            path.write_text(self.to_json())

    @classmethod
    def load(cls, path: str | Path) -> Curriculum:
        path = Path(path)
        if path.suffix == ".toml":
            return cls.from_dict(tomllib.loads(path.read_text()))
        return cls.from_dict(json.loads(path.read_text()))

    def table(self, label: str = "Epoch range") -> list[tuple[str, str]]:
        """Rows ``(range, psi)`` as in the paper's Table II (inclusive ranges); for per-episode
        sampling one row per stage (or the box) with the rule instead of a range."""
        if self.sampling == "box":
            lo_hi = ", ".join(f"{a:.2f}-{b:.2f}" for a, b in self.box().values())
            return [(f"0-{self.budget} (each episode: uniform in the box)", f"[{lo_hi}]")]
        if not self.is_sequence:
            return [(f"0-{self.budget} (each episode: {self.sampling})",
                     "[" + ", ".join(f"{v:.2f}" for v in s.params.values()) + "]")
                    for s in self.stages]
        rows = []
        for i, s in enumerate(self.stages):
            end = self.stages[i + 1].start - 1 if i + 1 < len(self.stages) else self.budget
            psi = ", ".join(f"{v:.2f}" for v in s.params.values())
            rows.append((f"{s.start}-{end}", f"[{psi}]"))
        return rows

    def __str__(self) -> str:
        return "\n".join(f"{r:>12}  {p}" for r, p in self.table())
