"""Small helpers shared across the package."""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from bocurriculum.errors import OutputError, ResumeError


def _reason(err: BaseException) -> str:
    """The short reason of an OS error (``Permission denied``), else its text."""
    return getattr(err, "strerror", None) or str(err)


def write_json_atomic(path: str | Path, data: Any) -> None:
    """Write JSON to a temporary file, then rename it over ``path``: a kill at any moment
    leaves either the old file or the new one, never half of one.

    Raises:
        OutputError: if the file cannot be written (naming it and the reason).
    """
    write_text_atomic(path, json.dumps(data, indent=2))


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write ``text`` to a temporary file, then rename it over ``path``.

    Raises:
        OutputError: if the file cannot be written (naming it and the reason).
    """
    write_bytes_atomic(path, text.encode())


def write_bytes_atomic(path: str | Path, data: bytes) -> None:
    """Write ``data`` to a temporary file, then rename it over ``path``.

    Raises:
        OutputError: if the file cannot be written (naming it and the reason).
    """
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def _fsync(path: Path) -> None:
    """Flush ``path`` (a file or a directory) to disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """The package's one way to write a file atomically: yields a temporary path beside
    ``path`` (``NAME.tmp.EXT``, so writers that go by the extension, such as a model's
    ``.zip`` or an image's ``.gif``, still see it) for the caller to write, then renames it
    over ``path``. A kill at any moment leaves the old file or the new one, never half of one,
    and so does a power loss: the file is flushed to disk before the rename and its directory
    after it. If the body raises, the temporary file is removed and ``path`` is untouched.

    Raises:
        OutputError: if the file cannot be written (naming it and the reason).
    """
    path = Path(path)
    tmp = path.with_name(f"{path.stem}.tmp{path.suffix}")
    try:
        yield tmp
        _fsync(tmp)  # the data on disk before the rename makes it the file
        os.replace(tmp, path)
        _fsync(path.parent)  # the rename itself, through a power loss
    except OSError as err:
        raise OutputError(
            f"cannot write {path} ({_reason(err)}); make its directory writable and check "
            "that the disk is not full, then rerun"
        ) from err
    finally:
        if tmp.exists():
            tmp.unlink()


def ensure_dir(path: str | Path, what: str = "output directory") -> Path:
    """Create the directory ``path`` (and its parents) if needed and check it is writable.

    Raises:
        OutputError: if a file stands where the directory (or one of its parents) should be,
            or the directory cannot be created or written; names the path and what to do.
    """
    path = Path(path)
    check_writable_dir(path, what)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputError(
            f"cannot create the {what} {path} ({_reason(err)}); choose another location"
        ) from err
    return path


def check_writable_dir(path: str | Path, what: str = "output directory") -> None:
    """Check, without creating anything, that ``path`` is (or can be created as) a writable
    directory.

    Raises:
        OutputError: naming the path, the problem and what to do.
    """
    path = Path(path)
    existing = path
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        where = "" if existing == path else f" ({existing} is a file)"
        raise OutputError(
            f"the {what} {path} is not a directory{where}; choose another path or move the "
            "file away"
        )
    if not os.access(existing, os.W_OK | os.X_OK):
        inside = "" if existing == path else f" (its parent {existing} is read-only)"
        raise OutputError(
            f"the {what} {path} is not writable{inside}; make it writable or choose another "
            "path"
        )


def read_json(path: str | Path, what: str, fix: str) -> Any:
    """Parse the JSON file ``path``.

    Args:
        path: the file.
        what: what the file holds, for the message (``"the run's summary"``).
        fix: what the user should do when it is damaged.

    Raises:
        FileNotFoundError: if it does not exist.
        ResumeError: if it cannot be read or is not valid JSON (cut off, overwritten); the
            message names the file, the problem and ``fix``.
    """
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        if isinstance(err, json.JSONDecodeError):
            reason = f"not valid JSON: {err.msg} (line {err.lineno}, column {err.colno})"
        elif isinstance(err, UnicodeDecodeError):
            reason = "not a text file"
        else:
            reason = _reason(err)
        raise ResumeError(
            f"{path} ({what}) is damaged or cut off ({reason}); {fix}"
        ) from err


def load_object(field: str, spec: str) -> Any:
    """The object ``spec`` names, for the config field ``field`` (named in every error):
    ``"package.module:ATTR"`` (an importable module; one in the working directory is found
    too, as ``python -m`` would) or ``"path/to/file.py:ATTR"`` (a Python file, loaded once
    per absolute path; relative paths are from the working directory). ``ATTR`` may be
    dotted (``Outer.Inner``).

    Raises:
        ConfigError: naming ``field``, the value and what is wrong, in one line.
    """
    import importlib
    import sys

    from bocurriculum.errors import ConfigError

    if not isinstance(spec, str) or spec.count(":") < 1 or not spec.rpartition(":")[2]:
        raise ConfigError(f"{field} must be 'module:ATTR' (an importable module) or "
                          f"'path/to/file.py:ATTR'; got {spec!r}")
    module_name, _, attr = spec.rpartition(":")
    if module_name.endswith(".py"):
        module = _load_file(field, spec, module_name)
    else:
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as err:
            top, cwd = module_name.partition(".")[0], os.getcwd()
            if err.name == top and cwd not in sys.path and (
                    Path(cwd, f"{top}.py").is_file() or Path(cwd, top).is_dir()):
                # a module of the working directory: a console script's sys.path starts at
                # its own bin directory, not there
                sys.path.append(cwd)
                return load_object(field, spec)
            raise ConfigError(f"{field} = {spec!r}: cannot import module {module_name!r} "
                              f"({err}); is it installed or on PYTHONPATH?") from None
        except ImportError as err:
            raise ConfigError(f"{field} = {spec!r}: cannot import module {module_name!r} "
                              f"({err}); is it installed or on PYTHONPATH?") from None
    obj: Any = module
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ConfigError(f"{field} = {spec!r}: {module_name!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    return obj


def _load_file(field: str, spec: str, filename: str):
    """The module of a Python file (``path/to/file.py``), loaded once per absolute path."""
    import hashlib
    import importlib.util
    import sys

    from bocurriculum.errors import ConfigError

    path = Path(filename).resolve()
    if not path.is_file():
        raise ConfigError(f"{field} = {spec!r}: no file {filename!r} (relative paths are "
                          f"from the working directory, {Path.cwd()})")
    name = "bocurriculum_user_" + hashlib.sha1(str(path).encode()).hexdigest()[:12]
    if name in sys.modules:
        return sys.modules[name]
    loader_spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(loader_spec)
    sys.modules[name] = module
    try:
        loader_spec.loader.exec_module(module)
    except Exception as err:  # noqa: BLE001 - any failure of the user's file, in one line
        del sys.modules[name]
        raise ConfigError(f"{field} = {spec!r}: {filename} failed to load: "
                          f"{type(err).__name__}: {err}") from None
    return module
