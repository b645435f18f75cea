"""A new env family's skeleton, for ``bocurriculum new-family NAME``.

The skeleton is ``template.py.txt`` beside this module (shipped as package data): a small,
complete family around a tiny env of its own, whose smoke study runs as written, with every
place a user edits marked ``# CHANGE:``. :func:`render` fills in the name; :func:`write` puts
it in a file, refusing to overwrite one unless told.
"""

from __future__ import annotations

import re
import shlex
from importlib import resources
from pathlib import Path
from string import Template

from bocurriculum.errors import ConfigError, OutputError
from bocurriculum.utils import ensure_dir, write_text_atomic

#: What a family name given to ``new-family`` must look like (it names the file too).
NAME_PATTERN = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,39}")
NAME_RULE = ("a letter followed by letters, digits or underscores, at most 40 characters "
             "(e.g. my_env)")


def check_name(name: str) -> str:
    """``name`` if it is a valid family name (:data:`NAME_RULE`), else a ConfigError."""
    if not isinstance(name, str) or not NAME_PATTERN.fullmatch(name):
        raise ConfigError(f"NAME must be {NAME_RULE}; got {name!r}")
    return name


def class_name(name: str) -> str:
    """The skeleton env's class name: ``my_env`` -> ``MyEnv``, ``reach`` -> ``ReachEnv``."""
    camel = "".join(part[:1].upper() + part[1:] for part in name.split("_") if part)
    if camel.lower().endswith("env"):
        camel = camel[:-3]
    return camel + "Env"


def template_text() -> str:
    return resources.files("bocurriculum.families").joinpath("template.py.txt").read_text()


def render(name: str, path: str | None = None) -> str:
    """The skeleton's text for family ``name``; ``path`` is the file name its docstring's
    command gives (default ``NAME_family.py``)."""
    check_name(name)
    spec = shlex.quote(f"{path or default_path(name)}:FAMILY")
    return Template(template_text()).substitute(name=name, cls=class_name(name), spec=spec)


def default_path(name: str) -> Path:
    return Path(f"{name}_family.py")


def write(name: str, out: str | Path | None = None, force: bool = False) -> Path:
    """Write the skeleton of family ``name`` to ``out`` (default ``./NAME_family.py``; an
    existing directory gets ``NAME_family.py`` inside it) and return its path.

    Raises:
        ConfigError: a bad name, or ``out`` not a ``.py`` file.
        OutputError: the file exists (and not ``force``), or cannot be written.
    """
    check_name(name)
    path = default_path(name) if out is None else Path(out)
    if path.is_dir():
        path = path / default_path(name)
    if path.suffix != ".py":
        raise ConfigError(f"--out must be a .py file (the family is loaded as PATH.py:FAMILY); "
                          f"got {str(path)!r}")
    if path.exists() and not force:
        raise OutputError(f"{path} already exists; pass --force to overwrite it, or choose "
                          "another --out")
    ensure_dir(path.parent, "directory of --out")
    write_text_atomic(path, render(name, str(path)))
    return path
