"""Environment families: what the study needs to know about an environment
(:class:`~bocurriculum.families.base.EnvFamily`), the built-in ones, and a user's own.

``get_family(spec)`` takes a built-in name (``carracing``, the default, or ``lunar-lander``),
``"module:ATTR"``, an :class:`EnvFamily` in any importable module (``[env] family =
"mypkg.envs:FAMILY"`` in a config file, ``--family`` on the command line), or
``"path/to/file.py:ATTR"``, one in a Python file.
"""

from __future__ import annotations

from functools import cache

from bocurriculum.errors import ConfigError
from bocurriculum.families.base import APPLY_MODES, EnvFamily, Metric, Param
from bocurriculum.utils import load_object

DEFAULT_FAMILY = "carracing"
#: The built-in families: name -> "module:ATTR" (loaded when first asked for).
BUILTIN = {
    "carracing": "bocurriculum.families.carracing:FAMILY",
    "lunar-lander": "bocurriculum.families.lunar_lander:FAMILY",
}


@cache
def get_family(spec: str | None = None) -> EnvFamily:
    """The family named by ``spec`` (see the module docstring); None is the default."""
    spec = DEFAULT_FAMILY if spec is None else spec
    if not isinstance(spec, str) or not spec:
        raise ConfigError(f"env.family must be a family name {sorted(BUILTIN)} or "
                          f"'module:ATTR'; got {spec!r}")
    target = BUILTIN.get(spec, spec)
    if ":" not in target:
        raise ConfigError(f"env.family must be one of {sorted(BUILTIN)}, 'module:ATTR' (an "
                          "EnvFamily in an importable module) or 'path/to/file.py:ATTR'; got "
                          f"{spec!r}")
    family = load_object("env.family", target)
    if not isinstance(family, EnvFamily):
        raise ConfigError(f"env.family = {spec!r} is {type(family).__name__!r}, not an "
                          "EnvFamily (bocurriculum.families.EnvFamily)")
    if "_spec" not in family.__dict__:
        object.__setattr__(family, "_spec", spec)
    return family


def get_setting(name: str, family: str | None = None):
    """The curriculum setting ``name`` of ``family`` (default: CarRacing's)."""
    return get_family(family).setting(name)


__all__ = ["APPLY_MODES", "BUILTIN", "DEFAULT_FAMILY", "EnvFamily", "Metric", "Param",
           "get_family", "get_setting"]
