"""Racing environments: CarRacing with obstacles and a variable turn rate.

``bocurriculum/CarRacingObstacles-v0`` is registered with Gymnasium when ``bocurriculum.envs``
is imported (``import bocurriculum`` alone registers nothing); the heavy modules load only at
``gymnasium.make``.

The env alone: physics, track, obstacles, sensors and renderer, importing nothing of the
package but its errors, so that it stands low in the layers (``scripts/layers.py``). What the
study knows of it, its family declaration, is :mod:`bocurriculum.families.carracing`; its part
of the report, :mod:`bocurriculum.report.carracing`.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

ENV_ID = "bocurriculum/CarRacingObstacles-v0"

if ENV_ID not in registry:
    register(id=ENV_ID, entry_point="bocurriculum.envs.car_racing:CarRacingObstacles")


def __getattr__(name: str):
    if name == "CarRacingObstacles":
        from bocurriculum.envs.car_racing import CarRacingObstacles

        return CarRacingObstacles
    raise AttributeError(name)


__all__ = ["ENV_ID", "CarRacingObstacles"]
