"""The exception hierarchy: one base class and a few meaningful subclasses, and the one-line
message of a pydantic validation error."""

from __future__ import annotations

import reprlib
from collections.abc import Mapping
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from pydantic import ValidationError


class TestbedError(Exception):
    """Base class of every error mjtestbed raises on purpose."""

    __test__ = False  # not a pytest test class, despite the name
    exit_code = 2  # the command's exit status (mjtestbed.runtime.resources.EXIT_CODES)


class ConfigError(TestbedError):
    """A configuration value (TOML, CLI flag or argument) breaks a rule."""


class TerrainError(TestbedError):
    """A heightmap, DEM or terrain analysis request is invalid."""


class SamplingError(TerrainError):
    """No admissible point exists for a sampling request."""


class PhysicsError(TestbedError):
    """A physics scene, spawn or vehicle command is invalid."""


class IcdError(TestbedError):
    """A wire message breaks the Interface Control Document."""


class ResourceError(TestbedError):
    """The machine refused a resource: disk space, file descriptors, a port, a writable folder.

    Attributes:
        exit_code: the command's exit status for this fault (see
            :mod:`mjtestbed.runtime.resources`).
    """

    def __init__(self, message: str, exit_code: int) -> None:
        super().__init__(message)
        self.exit_code = exit_code


class WorkerError(TestbedError):
    """A worker process of a sweep died (killed, or crashed) before its episode finished."""

    exit_code = 70  # EX_SOFTWARE (mjtestbed.runtime.resources.EXIT_WORKER_DIED)


def format_validation_error(
    exc: ValidationError, limit: int = 3, names: Mapping[str, str] | None = None
) -> str:
    """One line naming each failing field location and its rule (at most ``limit`` of them).

    Each part reads ``loc=value: rule`` with the offending value as a short (bounded, truncated)
    repr, or ``loc: rule`` for a missing field. ``names`` renames the first location element, so
    a CLI can name its flag (``{"physics_cell_size_m": "--physics-cell"}``).
    """
    parts = []
    for err in exc.errors(include_url=False)[:limit]:
        loc = [str(p) for p in err["loc"]]
        if loc and names and loc[0] in names:
            loc[0] = names[loc[0]]
        where = ".".join(loc) or "<message>"
        if err["type"] == "missing" or "input" not in err:
            parts.append(f"{where}: {err['msg']}")
        else:
            parts.append(f"{where}={_short_repr(err['input'])}: {err['msg']}")
    more = exc.error_count() - limit
    return "; ".join(parts) + (f"; and {more} more" if more > 0 else "")


_REPR = reprlib.Repr()
"""Bounded repr of offending values: a 100-entity message costs no more than a number."""
_REPR.maxlevel, _REPR.maxdict, _REPR.maxlist, _REPR.maxtuple = 2, 3, 4, 4
_REPR.maxstring = _REPR.maxother = 48


def _short_repr(value: object, width: int = 60) -> str:
    shown = _REPR.repr(value)
    return shown if len(shown) <= width else shown[: width - 3] + "..."
