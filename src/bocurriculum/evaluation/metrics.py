"""Per-episode metrics and their aggregation (the columns of the paper's Table I)."""

from __future__ import annotations

import csv
import math
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np

from bocurriculum.utils import atomic_path


@dataclass(frozen=True)
class EpisodeResult:
    """Outcome of one episode, from its last ``info``.

    ``grass_fraction`` is the fraction of physics steps with no wheel on a road tile (the
    authors' code divided by the non-grass steps instead; we report the fraction).
    ``collision_ratio`` is collisions / obstacles on the track (NaN without obstacles).
    """

    seed: int
    turn_rate: float
    obstacle_prob: float
    episode_return: float
    length: int
    steps: int
    tiles_visited: int
    tiles_total: int
    obstacles: int
    collisions: int
    grass_steps: int
    lap_complete: bool

    @property
    def collision_ratio(self) -> float:
        return self.collisions / self.obstacles if self.obstacles else math.nan

    @property
    def grass_fraction(self) -> float:
        return self.grass_steps / self.steps if self.steps else 0.0

    def row(self) -> dict:
        return {
            **asdict(self),
            "collision_ratio": self.collision_ratio,
            "grass_fraction": self.grass_fraction,
        }


def summarize(results: list[EpisodeResult]) -> dict[str, float]:
    """Mean (and std of the return) over episodes; the collision ratio over episodes that
    had obstacles."""
    if not results:
        raise ValueError("no episode results to summarize")
    ret = np.array([r.episode_return for r in results])
    ratios = [r.collision_ratio for r in results if r.obstacles]
    return {
        "episodes": len(results),
        "return_mean": float(ret.mean()),
        "return_std": float(ret.std()),
        "collision_ratio": float(np.mean(ratios)) if ratios else math.nan,
        "tiles_visited": float(np.mean([r.tiles_visited for r in results])),
        "grass_fraction": float(np.mean([r.grass_fraction for r in results])),
        "collisions": float(np.mean([r.collisions for r in results])),
        "lap_rate": float(np.mean([r.lap_complete for r in results])),
    }


def write_csv(results: list[EpisodeResult], path: str | Path) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp, tmp.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(results[0].row()))
        writer.writeheader()
        for r in results:
            writer.writerow(r.row())


def read_csv(path: str | Path) -> list[EpisodeResult]:
    names = {f.name: f.type for f in fields(EpisodeResult)}
    out = []
    with Path(path).open() as f:
        for row in csv.DictReader(f):
            kw = {}
            for name in names:
                v = row[name]
                if name == "lap_complete":
                    kw[name] = v == "True"
                elif name in ("turn_rate", "obstacle_prob", "episode_return"):
                    kw[name] = float(v)
                else:
                    kw[name] = int(v)
            out.append(EpisodeResult(**kw))
    return out
