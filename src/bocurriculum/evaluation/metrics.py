"""Per-episode results and their aggregation.

An :class:`EpisodeResult` holds what every env gives (seed, parameters, return, length) and
the metrics its family reads from the episode's last ``info`` (CarRacing's: tiles visited,
the track driven, obstacles hit, time off the road, the lap:
:mod:`bocurriculum.families.carracing`).
A metric or parameter reads as an attribute too (``result.length``, ``result.gravity``).
"""

from __future__ import annotations

import csv
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bocurriculum.utils import atomic_path

BASE_FIELDS = ("seed", "episode_return", "length")


@dataclass(frozen=True)
class EpisodeResult:
    """Outcome of one episode: its seed, parameters ``psi`` (name, value pairs), return,
    length in agent steps and its family's ``metrics`` (name, value pairs, in order)."""

    seed: int
    psi: tuple[tuple[str, float], ...]
    episode_return: float
    length: int
    metrics: tuple[tuple[str, Any], ...] = ()

    @property
    def params(self) -> dict[str, float]:
        return dict(self.psi)

    def __getattr__(self, name: str):
        if name.startswith("_") or name in ("seed", "psi", "episode_return", "length",
                                            "metrics"):
            raise AttributeError(name)
        for k, v in (*self.psi, *self.metrics):
            if k == name:
                return v
        raise AttributeError(f"EpisodeResult has no parameter or metric {name!r}")

    def row(self) -> dict:
        return {"seed": self.seed, **dict(self.psi), "episode_return": self.episode_return,
                "length": self.length, **dict(self.metrics)}


def summarize(results: list[EpisodeResult], family) -> dict[str, float]:
    """Mean and std of the return over episodes, then the family's metric summaries (each
    metric's mean; a ratio over the episodes where it is defined)."""
    if not results:
        raise ValueError("no episode results to summarize")
    ret = np.array([r.episode_return for r in results])
    return {"episodes": len(results), "return_mean": float(ret.mean()),
            "return_std": float(ret.std()),
            **family.summarize_metrics([dict(r.metrics) for r in results])}


def write_csv(results: list[EpisodeResult], path: str | Path) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp, tmp.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(results[0].row()))
        writer.writeheader()
        for r in results:
            writer.writerow(r.row())


def _parse(value: str, kind: str):
    if kind == "bool":
        return value == "True"
    if kind == "int":
        return int(value)
    return float(value)


def read_csv(path: str | Path, family) -> list[EpisodeResult]:
    """The results :func:`write_csv` wrote for an env of ``family``."""
    names = family.param_names
    kinds: Mapping[str, str] = family.metric_kinds()
    out = []
    with Path(path).open() as f:
        reader = csv.DictReader(f)
        missing = [c for c in (*BASE_FIELDS, *names, *kinds) if c not in (reader.fieldnames or ())]
        if missing:
            raise ValueError(f"{path}: not an evaluation of family {family.name!r}; its columns "
                             f"lack {missing}")
        for row in reader:
            out.append(EpisodeResult(
                seed=int(row["seed"]),
                psi=tuple((n, float(row[n])) for n in names),
                episode_return=float(row["episode_return"]),
                length=int(row["length"]),
                metrics=tuple((m, _parse(row[m], k)) for m, k in kinds.items())))
    return out
