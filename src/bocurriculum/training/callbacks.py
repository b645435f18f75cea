"""Your own Stable-Baselines3 callbacks in every training run of a study.

A study trains in worker processes (local or on Ray nodes), so it cannot hand them one object:
it hands them a *reference* to a callback class, ``"package.module:Class"`` or
``"path/to/file.py:Class"``, and each run makes its own instance with no arguments
(``[train] callbacks = [...]`` in a config, or ``run_study(cfg, out, callbacks=[MyClass])``).
A callback that wants to know which run it watches defines ``set_run(run)``: before training
starts it receives a :class:`RunInfo` (directory, scheme, seed, curriculum, config), which is
how the trackers of :mod:`bocurriculum.training.tracking` name their runs.

Callbacks watch; they are not part of a run's identity (like ``train.device``). One that
stops training early (``_on_step`` returning ``False``) ends its run short of its budget,
and that run's numbers are then its own doing. A resumed run calls them from the resume on;
a run that forks a shared training prefix (``train.share_prefixes``) calls them from the
fork on.
"""

from __future__ import annotations

import inspect
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bocurriculum.errors import ConfigError
from bocurriculum.utils import load_object


@dataclass(frozen=True)
class RunInfo:
    """The training run a callback watches (given to its ``set_run`` before training).

    Attributes:
        run_dir: the run's directory (its files: ``episodes.csv``, models, checkpoints).
        scheme: the run's label (``default``, ``manual``, ``bo``, ``bo-trial-3`` ...).
        seed: its training seed.
        curriculum: its curriculum as a dict (``Curriculum.to_dict``).
        config: the study's configuration as nested dicts (its identity).
        start_timestep: the timestep it starts from (0, or where it resumes or forks).
    """

    run_dir: str
    scheme: str
    seed: int
    curriculum: dict = field(default_factory=dict)
    config: dict = field(default_factory=dict)
    start_timestep: int = 0

    @property
    def name(self) -> str:
        """A name unique within a study: the run directory's last two parts
        (``default/seed_03``, ``trial_004/seed_01``)."""
        parts = Path(self.run_dir).parts
        return "/".join(parts[-2:])


def callback_spec(obj: Any, field: str = "callbacks") -> str:
    """The reference a worker process loads ``obj`` by: a string is checked and kept; a
    class becomes ``"module:Class"`` (``"path/to/script.py:Class"`` for a class of the
    running script).

    Raises:
        ConfigError: for an instance (each run makes its own), or a class defined where
            no other process can import it (an interactive session, a function's body).
    """
    if isinstance(obj, str):
        return obj
    if not inspect.isclass(obj):
        raise ConfigError(f"{field}: pass the callback's class, not an instance (got "
                          f"{type(obj).__name__!r}): every training run makes its own, in its "
                          "own process")
    if "<locals>" in obj.__qualname__:
        raise ConfigError(f"{field}: {obj.__qualname__} is defined inside a function; define it "
                          "at a module's top level, so that worker processes can import it")
    module = obj.__module__
    if module in ("__main__", "__mp_main__"):
        path = getattr(sys.modules.get(module), "__file__", None)
        if not path:
            raise ConfigError(f"{field}: {obj.__qualname__} is defined in an interactive "
                              "session; define it in a .py file (a module, or the script) so "
                              "that worker processes can import it")
        return f"{Path(path).resolve()}:{obj.__qualname__}"
    return f"{module}:{obj.__qualname__}"


def load_callbacks(specs: Sequence[str], field: str = "train.callbacks") -> list[Any]:
    """One fresh instance of each callback class ``specs`` names.

    Raises:
        ConfigError: naming the entry, for a reference that does not load, is not a
            Stable-Baselines3 ``BaseCallback`` class, or cannot be made without arguments.
    """
    from stable_baselines3.common.callbacks import BaseCallback

    out = []
    for i, spec in enumerate(specs):
        where = f"{field}[{i}]"
        cls = load_object(where, spec)
        if not (inspect.isclass(cls) and issubclass(cls, BaseCallback)):
            raise ConfigError(f"{where} = {spec!r} is {type(cls).__name__!r}, not a "
                              "Stable-Baselines3 callback class (a subclass of "
                              "stable_baselines3.common.callbacks.BaseCallback)")
        try:
            out.append(cls())
        except Exception as err:  # noqa: BLE001 - the user's constructor, in one line
            raise ConfigError(f"{where} = {spec!r}: making one with no arguments failed "
                              f"({type(err).__name__}: {err}); every run makes its own with "
                              "no arguments: read settings from environment variables or "
                              "class attributes") from None
    return out


def bind(callbacks: Sequence[Any], run: RunInfo) -> None:
    """Tell each callback with a ``set_run`` method which run it watches."""
    for cb in callbacks:
        if callable(getattr(cb, "set_run", None)):
            cb.set_run(run)
