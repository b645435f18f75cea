"""Evaluation sets and the fixed episode lists drawn from them.

Every episode of an evaluation is an :class:`EpisodeSpec` (a track seed and the parameters
``psi``). The lists are pure functions of (set, split, n), so every policy meets the very same
tracks and comparisons between policies are paired. Test and validation seeds come from
disjoint ranges, and both lie far above the seeds used by training environments; model
selection (the BO objective, best-on-validation checkpoints) only ever sees validation seeds.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from bocurriculum.errors import ConfigError
from bocurriculum.seeds import SPLIT_SIZE, TEST_SEED_BASE, VALIDATION_SEED_BASE

SPLITS = {"test": TEST_SEED_BASE, "validation": VALIDATION_SEED_BASE}


@dataclass(frozen=True)
class EvalSet:
    """A discrete set of environment parameter points (values of ``names``, in order), one
    drawn uniformly per episode. The points are stored as tuples of floats, however given."""

    name: str
    names: tuple[str, ...]
    params: tuple[tuple[float, ...], ...]
    description: str = ""

    def __post_init__(self):
        if not self.params or any(len(p) != len(self.names) for p in self.params):
            raise ConfigError(f"evaluation set {self.name!r}: every point must give a value "
                              f"for each of {list(self.names)}; got {list(self.params)}")
        object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "params",
                           tuple(tuple(float(v) for v in p) for p in self.params))

    def point(self, i: int) -> dict[str, float]:
        return dict(zip(self.names, self.params[i]))


@dataclass(frozen=True)
class SettingSets:
    """The evaluation sets of one curriculum setting: easy, hard and five difficulty levels."""

    easy: str
    hard: str
    buckets: tuple[str, ...]


def grid(*axes) -> tuple[tuple[float, ...], ...]:
    """Every combination of the values of ``axes`` (one sequence per parameter)."""
    import itertools

    return tuple(itertools.product(*axes))


@dataclass(frozen=True)
class EpisodeSpec:
    """One evaluation episode: a seed and its parameters ``psi`` (name, value pairs); a
    parameter reads as an attribute too (``spec.gravity``)."""

    seed: int
    psi: tuple[tuple[str, float], ...]

    @property
    def params(self) -> dict[str, float]:
        return dict(self.psi)

    def __getattr__(self, name: str):
        if name.startswith("_") or name in ("seed", "psi"):
            raise AttributeError(name)
        for k, v in self.psi:
            if k == name:
                return v
        raise AttributeError(f"EpisodeSpec has no parameter {name!r}; it has "
                             f"{[k for k, _ in self.psi]}")


def episode_specs(eval_set: EvalSet, n: int, split: str = "test", offset: int = 0
                  ) -> list[EpisodeSpec]:
    """The fixed list of ``n`` episodes of ``eval_set`` on the ``split`` seeds.

    Episode ``i`` has seed ``base + offset + i``; ``psi`` is drawn from a generator seeded by
    the set's name and the split, so the same call always returns the same list.
    """
    if split not in SPLITS:
        raise ConfigError(f"split must be one of {sorted(SPLITS)}; got {split!r}")
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ConfigError(f"the number of episodes must be a positive integer; got {n!r}")
    if offset < 0 or offset + n > SPLIT_SIZE:
        raise ConfigError(f"episodes must fit in {SPLIT_SIZE} seeds; got offset={offset}, n={n}")
    if not isinstance(eval_set, EvalSet):
        raise ConfigError(f"episode_specs takes an EvalSet (family.eval_set(name)); got "
                          f"{eval_set!r}")
    rng = np.random.default_rng([zlib.crc32(f"{eval_set.name}/{split}".encode()), offset])
    picks = rng.integers(len(eval_set.params), size=n)
    base = SPLITS[split] + offset
    return [EpisodeSpec(base + i, tuple(zip(eval_set.names, eval_set.params[j])))
            for i, j in enumerate(picks)]
