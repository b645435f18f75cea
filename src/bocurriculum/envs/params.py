"""The environment parameters ``psi`` and their allowed ranges (no heavy imports, so that
configuration code can validate without loading Box2D)."""

from __future__ import annotations

from typing import Any

from bocurriculum.errors import check_range

PARAM_RANGES: dict[str, tuple[float, float]] = {
    "turn_rate": (0.05, 1.0),  # kappa, rad per track step
    "obstacle_prob": (0.0, 1.0),  # p, per road tile
}


def validate_params(turn_rate: Any, obstacle_prob: Any) -> tuple[float, float]:
    """Check the two environment parameters; return them as floats.

    Raises:
        ConfigError (a ``ValueError``): naming the parameter, its allowed range and the value.
    """
    return (
        check_range("turn_rate", turn_rate, *PARAM_RANGES["turn_rate"]),
        check_range("obstacle_prob", obstacle_prob, *PARAM_RANGES["obstacle_prob"]),
    )
