"""The paper's curriculum settings: which parameters change, their stages, the authors'
manual and BO changepoints, the BO bounds and hyperparameters (``shared/notes``).

All changepoints here are for the paper's budget of 1000 episodes; presets with a smaller
budget scale them (and the bounds and length scales) proportionally.
"""

from __future__ import annotations

from dataclasses import dataclass

from bocurriculum.curriculum.core import Curriculum
from bocurriculum.errors import ConfigError

PAPER_EPISODES = 1000
DEFAULT_PARAMS = {"turn_rate": 0.31, "obstacle_prob": 0.05}


@dataclass(frozen=True)
class Setting:
    """One curriculum setting of the paper."""

    name: str
    stages: tuple[dict, ...]
    manual: tuple[int, ...]
    paper_bo: tuple[int, ...]
    bounds: tuple[tuple[int, int], ...]
    length_scales: tuple[float, ...]
    ucb_lambda: float
    learning_rate: float
    warmup: tuple[tuple[int, ...], ...] | None = None

    def curriculum(self, changepoints, budget: int = PAPER_EPISODES) -> Curriculum:
        """The curriculum with ``changepoints`` given for ``budget`` episodes."""
        return Curriculum.from_changepoints(list(changepoints), list(self.stages), budget)

    def manual_curriculum(self, budget: int = PAPER_EPISODES) -> Curriculum:
        return self.curriculum(self.manual).scaled(budget)

    def scaled_bounds(self, budget: int) -> list[tuple[int, int]]:
        """The BO bounds for ``budget`` episodes; a range that rounds to a single value is
        widened to two (tiny budgets such as the smoke preset's)."""
        f = budget / PAPER_EPISODES
        out = []
        for lo, hi in self.bounds:
            lo_s, hi_s = round(lo * f), round(hi * f)
            out.append((lo_s, max(hi_s, lo_s + 1)))
        return out

    def scaled_length_scales(self, budget: int) -> list[float]:
        return [ls * budget / PAPER_EPISODES for ls in self.length_scales]


def _both(k, p):
    return {"turn_rate": k, "obstacle_prob": p}


SETTINGS: dict[str, Setting] = {
    "both": Setting(
        name="both",
        stages=(_both(0.31, 0.05), _both(0.41, 0.07), _both(0.51, 0.09), _both(0.61, 0.11)),
        manual=(198, 396, 775),
        paper_bo=(161, 418, 737),
        bounds=((150, 250), (330, 450), (730, 830)),
        length_scales=(19.9, 26.5, 21.15),
        ucb_lambda=1.9,
        learning_rate=2e-4,
        warmup=((158, 334, 735), (178, 365, 748), (198, 396, 775), (218, 427, 795),
                (238, 442, 820)),
    ),
    "turn_rate": Setting(
        name="turn_rate",
        stages=tuple(_both(k, 0.0) for k in (0.31, 0.41, 0.51, 0.61)),
        manual=(230, 460, 756),
        paper_bo=(239, 442, 711),
        bounds=((150, 250), (360, 460), (660, 760)),
        length_scales=(19.9, 26.5, 21.15),
        ucb_lambda=2.0,
        learning_rate=2.5e-4,
    ),
    "obstacles": Setting(
        name="obstacles",
        stages=tuple(_both(0.31, p) for p in (0.05, 0.07, 0.09, 0.11)),
        manual=(120, 240, 660),
        paper_bo=(101, 238, 670),
        bounds=((100, 150), (220, 260), (630, 700)),
        length_scales=(19.9, 26.5, 21.15),
        ucb_lambda=3.1,
        learning_rate=4.75e-4,
    ),
}


def get_setting(name: str) -> Setting:
    if name not in SETTINGS:
        raise ConfigError(f"setting must be one of {sorted(SETTINGS)}; got {name!r}")
    return SETTINGS[name]
