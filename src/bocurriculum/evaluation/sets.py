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

H_KAPPA = (0.31, 0.41, 0.51, 0.61, 0.71)
H_P = (0.05, 0.07, 0.09, 0.11, 0.13)
#: The ``harder`` setting's levels (not the paper's): turn rate to 0.9, obstacles to 0.2.
X_KAPPA = (0.31, 0.46, 0.60, 0.75, 0.90)
X_P = (0.05, 0.09, 0.125, 0.16, 0.20)

SPLITS = {"test": TEST_SEED_BASE, "validation": VALIDATION_SEED_BASE}


@dataclass(frozen=True)
class EvalSet:
    """A discrete set of environment parameters, one drawn uniformly per episode."""

    name: str
    params: tuple[tuple[float, float], ...]  # (turn_rate, obstacle_prob)
    description: str = ""


def _grid(kappas, ps):
    return tuple((k, p) for k in kappas for p in ps)


EVAL_SETS: dict[str, EvalSet] = {
    "easy": EvalSet("easy", ((0.31, 0.05),), "the default environment (0.31, 0.05)"),
    "hard": EvalSet("hard", _grid(H_KAPPA, H_P), "kappa x p grid, 5 x 5, drawn per episode"),
    **{
        f"bucket{i + 1}": EvalSet(
            f"bucket{i + 1}", ((H_KAPPA[i], H_P[i]),), f"difficulty level {i + 1} of 5"
        )
        for i in range(5)
    },
    "kappa_easy": EvalSet("kappa_easy", ((0.31, 0.0),), "appendix: kappa 0.31, no obstacles"),
    "kappa_hard": EvalSet("kappa_hard", _grid(H_KAPPA, (0.0,)), "appendix: kappa alone, p = 0"),
    "p_easy": EvalSet("p_easy", ((0.31, 0.05),), "appendix: p 0.05, kappa 0.31"),
    "p_hard": EvalSet("p_hard", _grid((0.31,), H_P), "appendix: p alone, kappa = 0.31"),
    **{
        f"kappa_bucket{i + 1}": EvalSet(f"kappa_bucket{i + 1}", ((H_KAPPA[i], 0.0),))
        for i in range(5)
    },
    **{f"p_bucket{i + 1}": EvalSet(f"p_bucket{i + 1}", ((0.31, H_P[i]),)) for i in range(5)},
    "x_easy": EvalSet("x_easy", ((0.31, 0.05),), "harder: the default environment"),
    "x_hard": EvalSet("x_hard", _grid(X_KAPPA, X_P), "harder: kappa x p grid to (0.9, 0.2)"),
    **{
        f"x_bucket{i + 1}": EvalSet(
            f"x_bucket{i + 1}", ((X_KAPPA[i], X_P[i]),), f"harder: difficulty level {i + 1}")
        for i in range(5)
    },
}
BUCKETS = tuple(f"bucket{i + 1}" for i in range(5))


@dataclass(frozen=True)
class SettingSets:
    """The evaluation sets of one curriculum setting: easy, hard and five difficulty levels."""

    easy: str
    hard: str
    buckets: tuple[str, ...]


SETTING_SETS = {
    "both": SettingSets("easy", "hard", BUCKETS),
    "turn_rate": SettingSets(
        "kappa_easy", "kappa_hard", tuple(f"kappa_bucket{i + 1}" for i in range(5))
    ),
    "obstacles": SettingSets("p_easy", "p_hard", tuple(f"p_bucket{i + 1}" for i in range(5))),
    "harder": SettingSets("x_easy", "x_hard", tuple(f"x_bucket{i + 1}" for i in range(5))),
}


def get_set(name: str) -> EvalSet:
    if name not in EVAL_SETS:
        raise ConfigError(f"evaluation set must be one of {sorted(EVAL_SETS)}; got {name!r}")
    return EVAL_SETS[name]


@dataclass(frozen=True)
class EpisodeSpec:
    """One evaluation episode: a track seed and its parameters."""

    seed: int
    turn_rate: float
    obstacle_prob: float


def episode_specs(set_name: str, n: int, split: str = "test", offset: int = 0) -> list[EpisodeSpec]:
    """The fixed list of ``n`` episodes of ``set_name`` on the ``split`` seeds.

    Episode ``i`` has seed ``base + offset + i``; ``psi`` is drawn from a generator seeded by
    the set's name and the split, so the same call always returns the same list.
    """
    if split not in SPLITS:
        raise ConfigError(f"split must be one of {sorted(SPLITS)}; got {split!r}")
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ConfigError(f"the number of episodes must be a positive integer; got {n!r}")
    if offset < 0 or offset + n > SPLIT_SIZE:
        raise ConfigError(f"episodes must fit in {SPLIT_SIZE} seeds; got offset={offset}, n={n}")
    eval_set = get_set(set_name)
    rng = np.random.default_rng([zlib.crc32(f"{set_name}/{split}".encode()), offset])
    picks = rng.integers(len(eval_set.params), size=n)
    base = SPLITS[split] + offset
    return [EpisodeSpec(base + i, *eval_set.params[j]) for i, j in enumerate(picks)]
