"""What several commands share: ``--set dotted.key=value`` overrides, the external-SUT and AO
options, and the checks that turn a bad flag value into a one-line error naming the flag."""

from __future__ import annotations

import contextlib
import json
import math
import tomllib
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer
from pydantic import BaseModel, ValidationError
from rich.console import Console

from mjtestbed.errors import ConfigError

SET_HELP = (
    "Config override dotted.key=value, repeatable; the value is read as TOML "
    '(5, 0.4, true, inf, nan, "text", [1, 2]), else as JSON (null, Infinity), else as text.'
)
"""Help text of a ``--set`` option."""


def parse_set_value(raw: str) -> Any:
    """One ``--set`` value: a TOML value, else a JSON value, else the text itself.

    TOML first, so ``inf`` and ``nan`` are floats (and refused by the config's finite-number
    rule with the field's name) rather than the strings ``"inf"``/``"nan"``; JSON second for
    ``null`` (unset an optional field), ``Infinity``, ``NaN`` and JSON objects.
    """
    text = raw.strip()
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        pass
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def parse_set(items: Iterable[str]) -> dict[str, Any]:
    """``["a.b=1", "c=x"]`` -> ``{"a.b": 1, "c": "x"}`` (see :func:`parse_set_value`).

    Raises:
        ConfigError: an item without ``=`` or without a key.
    """
    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set {item!r} must look like dotted.key=value")
        out[key.strip()] = parse_set_value(raw)
    return out


SUT_CMD_HELP = (
    'Launch an external SUT per worker: "COMMAND {endpoint}" (no shell; {endpoint} is replaced '
    "by the ZeroMQ endpoint it must connect to). It drives every episode in lockstep."
)
SUT_ENDPOINT_HELP = (
    "Bind this ZeroMQ endpoint (e.g. tcp://127.0.0.1:5600) and wait for an already-running "
    "external SUT to connect (one worker)."
)
SUT_DEADLINE_HELP = "Wall-clock seconds an external SUT may take per command."
SUT_CONNECT_HELP = "Seconds to wait for an external SUT to connect."
SUT_SPIN_US = 500.0
"""Default of ``--sut-spin-us`` (``SutLink.spin_s`` in µs)."""
SUT_SPIN_HELP = (
    "Microseconds each wait for an external SUT's command polls without sleeping before it "
    "sleeps (0: sleep at once). Cuts the lockstep round trip of a fast SUT; costs a slow one at "
    "most this much CPU a tick."
)

SutCmdOption = Annotated[str | None, typer.Option("--sut-cmd", help=SUT_CMD_HELP)]
"""``--sut-cmd`` as a Typer parameter type (default None)."""
SutEndpointOption = Annotated[str | None, typer.Option("--sut-endpoint", help=SUT_ENDPOINT_HELP)]
"""``--sut-endpoint`` as a Typer parameter type (default None)."""
SutDeadlineOption = Annotated[float, typer.Option("--sut-deadline", help=SUT_DEADLINE_HELP)]
"""``--sut-deadline`` as a Typer parameter type (default 1.0)."""
SutConnectOption = Annotated[float, typer.Option("--sut-connect-timeout", help=SUT_CONNECT_HELP)]
"""``--sut-connect-timeout`` as a Typer parameter type (default 10.0)."""
SutSpinOption = Annotated[float, typer.Option("--sut-spin-us", help=SUT_SPIN_HELP)]
"""``--sut-spin-us`` as a Typer parameter type (default :data:`SUT_SPIN_US`)."""


def sut_link_of(
    sut_cmd: str | None,
    sut_endpoint: str | None,
    deadline_s: float,
    connect_timeout_s: float,
    spin_us: float = SUT_SPIN_US,
    *,
    sut: str | None = None,
) -> Any:
    """The :class:`~mjtestbed.sut.remote.SutLink` of the external-SUT flags (None without them).

    Raises:
        ConfigError: ``--sut`` with an external SUT, or a bad flag value (named).
    """
    if not (isinstance(spin_us, int | float) and 0 <= spin_us < 1e6):
        raise ConfigError(f"--sut-spin-us={spin_us!r} must be a number of µs in [0, 1000000)")
    if sut_cmd is None and sut_endpoint is None:
        return None
    if sut is not None:
        raise ConfigError(
            "--sut names a built-in planner; with --sut-cmd/--sut-endpoint the external SUT "
            "drives the vehicle instead, so give one or the other"
        )
    from mjtestbed.sut.remote import SutLink

    return SutLink(
        cmd=sut_cmd,
        endpoint=sut_endpoint,
        deadline_s=deadline_s,
        connect_timeout_s=connect_timeout_s,
        spin_s=spin_us / 1e6,
    )


TERRAIN_FILE_HELP = (
    "A DEM (GeoTIFF, DTED, SRTM .hgt) or heightmap file whose AO replaces the config's terrain."
)
BBOX_HELP = (
    "The AO cut from --terrain-file: W,S,E,N in WGS-84 lon/lat degrees (or in the file's CRS "
    "with --bbox-crs file); read windowed, only these pixels."
)
BBOX_CRS_HELP = "CRS of --bbox: lonlat (WGS-84 degrees) or file (the file's own CRS units)."


def ao_terrain(
    terrain_file: Any, bbox: str | None, bbox_crs: str, resample_m: float | None = None
) -> dict[str, Any] | None:
    """The ``terrain`` fields of ``--terrain-file/--bbox/--bbox-crs`` (None without them).

    Raises:
        ConfigError: ``--bbox`` without ``--terrain-file``, a bad bbox or CRS name.
    """
    from pathlib import Path

    from mjtestbed.errors import TerrainError
    from mjtestbed.terrain.io import parse_bbox

    if terrain_file is None:
        if bbox is not None:
            raise ConfigError("--bbox cuts an AO from --terrain-file: give the file too")
        return None
    if bbox_crs not in ("lonlat", "file"):
        raise ConfigError(f"--bbox-crs={bbox_crs!r} is not one of lonlat, file")
    try:
        box = list(parse_bbox(bbox)) if bbox is not None else None
    except TerrainError as exc:
        raise ConfigError(f"--bbox: {exc}") from None
    path = Path(terrain_file)
    if not path.is_file():
        raise ConfigError(f"--terrain-file {str(path)!r} does not exist")
    out: dict[str, Any] = {"file": str(path.resolve()), "bbox": box, "bbox_crs": bbox_crs}
    if resample_m is not None:
        out["resample_m"] = resample_m
    return out


_M = TypeVar("_M", bound=BaseModel)


def model_from_flags(cls: type[_M], data: dict[str, Any], flags: dict[str, str]) -> _M:
    """Validate ``data`` as ``cls``; a rule broken by a user's value is a one-line ConfigError.

    Args:
        cls: the pydantic config model.
        data: field values (from flags, or a loaded config plus flag overrides).
        flags: field name -> CLI flag, so the message names the flag the user typed
            (``--physics-cell=0.0: Input should be greater than 0``).

    Raises:
        ConfigError: naming the flag (or field), the offending value and the rule.
    """
    from mjtestbed.icd import format_validation_error

    try:
        return cls.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(exc, names=flags)) from None


def positive_flag(value: float | None, flag: str) -> float | None:
    """Check an optional length flag is finite and > 0 (metres).

    Raises:
        ConfigError: ``--flag=value must be > 0 m``.
    """
    if value is not None and not (math.isfinite(value) and value > 0):
        raise ConfigError(f"{flag}={value:g} must be a finite length > 0 m")
    return value


@contextlib.contextmanager
def saved_on_interrupt(out_dir: Path | str, what: str) -> Iterator[None]:
    """Ctrl-C inside: say that the finished ``what`` are kept in ``out_dir`` and how to finish
    them (``--resume``), then exit with status 130."""
    try:
        yield
    except KeyboardInterrupt:
        Console(stderr=True, soft_wrap=True).print(
            f"[yellow]interrupted:[/] finished {what} are saved in {out_dir}; "
            "run the same command with --resume to finish"
        )
        raise typer.Exit(130) from None
