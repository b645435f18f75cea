"""Environment families: what the study needs to know about an environment
(:class:`~bocurriculum.families.base.EnvFamily`), the built-in ones, and a user's own.

``get_family(spec)`` takes a built-in name (``carracing``, the default, or ``lunar-lander``),
``"module:ATTR"``, an :class:`EnvFamily` in any importable module (``[env] family =
"mypkg.envs:FAMILY"`` in a config file, ``--family`` on the command line), or
``"path/to/file.py:ATTR"``, one in a Python file.
"""

from __future__ import annotations

import importlib
from functools import cache

from bocurriculum.errors import ConfigError
from bocurriculum.families.base import APPLY_MODES, EnvFamily, Metric, Param

DEFAULT_FAMILY = "carracing"
#: The built-in families: name -> "module:ATTR" (loaded when first asked for).
BUILTIN = {
    "carracing": "bocurriculum.envs.family:FAMILY",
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
        raise ConfigError(f"env.family must be one of {sorted(BUILTIN)} or 'module:ATTR' (an "
                          f"EnvFamily in an importable module); got {spec!r}")
    module_name, _, attr = target.rpartition(":")
    if module_name.endswith(".py"):
        module = _load_file(spec, module_name)
    else:
        try:
            module = importlib.import_module(module_name)
        except ImportError as err:
            raise ConfigError(f"env.family = {spec!r}: cannot import module {module_name!r} "
                              f"({err}); is it installed or on PYTHONPATH?") from None
    if not hasattr(module, attr):
        raise ConfigError(f"env.family = {spec!r}: module {module_name!r} has no attribute "
                          f"{attr!r}")
    family = getattr(module, attr)
    if not isinstance(family, EnvFamily):
        raise ConfigError(f"env.family = {spec!r} is {type(family).__name__!r}, not an "
                          "EnvFamily (bocurriculum.families.EnvFamily)")
    if "_spec" not in family.__dict__:
        object.__setattr__(family, "_spec", spec)
    return family


def _load_file(spec: str, filename: str):
    """The module of a Python file (``path/to/file.py``), loaded once per absolute path."""
    import hashlib
    import importlib.util
    import sys
    from pathlib import Path

    path = Path(filename).resolve()
    if not path.is_file():
        raise ConfigError(f"env.family = {spec!r}: no file {filename!r} (relative paths are "
                          f"from the working directory, {Path.cwd()})")
    name = "bocurriculum_family_" + hashlib.sha1(str(path).encode()).hexdigest()[:12]
    if name in sys.modules:
        return sys.modules[name]
    loader_spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(loader_spec)
    sys.modules[name] = module
    try:
        loader_spec.loader.exec_module(module)
    except Exception as err:  # noqa: BLE001 - any failure of the user's file, in one line
        del sys.modules[name]
        raise ConfigError(f"env.family = {spec!r}: {filename} failed to load: "
                          f"{type(err).__name__}: {err}") from None
    return module


def get_setting(name: str, family: str | None = None):
    """The curriculum setting ``name`` of ``family`` (default: CarRacing's)."""
    return get_family(family).setting(name)


__all__ = ["APPLY_MODES", "BUILTIN", "DEFAULT_FAMILY", "EnvFamily", "Metric", "Param",
           "get_family", "get_setting"]
