"""The package's exceptions.

Every user-facing error derives from :class:`BocurriculumError` and from the builtin it
refines, so callers can catch either ``ValueError`` or the package's own type.
"""

from __future__ import annotations

import numbers


class BocurriculumError(Exception):
    """Base class of the package's errors."""


class ConfigError(BocurriculumError, ValueError):
    """A configuration field breaks a rule; the message names the field, the rule and the value."""


class ResumeError(BocurriculumError, RuntimeError):
    """A run directory holds work that does not match the command that tries to resume it,
    or a file in it is damaged (cut off, not the format it should be)."""


class ModelError(BocurriculumError, ValueError):
    """A saved model cannot be read, or does not fit the environment it is asked to drive."""


class OutputError(BocurriculumError, OSError):
    """An output path cannot be created or written (a file where a directory must be, no
    write permission, a full disk)."""


class MissingExtraError(BocurriculumError, ImportError):
    """An optional dependency (an extra such as ``ray``) is needed but not installed."""


class ScriptGuardError(BocurriculumError, RuntimeError):
    """A script starts the package's worker processes without an
    ``if __name__ == "__main__":`` guard (every worker imports the script again)."""


class ClusterError(BocurriculumError, ConnectionError):
    """A Ray cluster does not answer at the given address."""


def check_range(name: str, value: object, low: float, high: float) -> float:
    """Return ``value`` as a float if it is a real number in ``[low, high]``, else raise.

    Raises:
        ConfigError: naming the parameter, the allowed range and the value.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ConfigError(
            f"{name} must be a number in [{low}, {high}]; got {value!r} of type "
            f"{type(value).__name__}"
        )
    if not (low <= float(value) <= high):
        raise ConfigError(f"{name} must be in [{low}, {high}]; got {value!r}")
    return float(value)
