"""What several commands share: ``--set dotted.key=value`` overrides, the external-SUT and AO
options, and the checks that turn a bad flag value into a one-line error naming the flag."""

from __future__ import annotations

import contextlib
import json
import math
import os
import tomllib
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer
from pydantic import BaseModel, ValidationError
from rich.console import Console

from mjtestbed.errors import ConfigError


def preset_help(what: str, default: str | None = None) -> str:
    """Help of a ``--preset`` option: ``what`` it does, the shipped presets by name, and what
    happens without it (``default``; None for a required option)."""
    from mjtestbed.paths import data_dir

    names = ", ".join(sorted(p.stem for p in data_dir("terrain").glob("*.toml")))
    shown = "" if default is None else f" (default: {default})"
    return f"{what}: {names} (terrain/*.toml), or a preset TOML's path{shown}."


PRESET_SIZE_HELP = "Preset grid size, posts per side (default: the preset's own size)."
"""Help of a ``--size`` option that overrides a preset's ``size``."""
Z_RANGE_HELP = (
    "PNG elevation range ZMIN,ZMAX in metres (default: the sidecar's; required without one)."
)
"""Help of ``--z-range`` (a PNG heightmap's intensity range)."""
CELL_SIZE_HELP = "Cell size (m, > 0) of a PNG/npy (default: its sidecar's, else 1 m)."
"""Help of ``--cell-size`` (a PNG's or ``.npy``'s spacing; it wins over the sidecar)."""


def workers_help(more: str = "") -> str:
    """Help of a ``--workers`` option whose None is the runner's default, the CPUs this process
    may use, counted when the help is built (``more``: a case that fixes another number).

    The count is :func:`mjtestbed.experiments.runner.default_workers`'s rule (a test holds them
    equal), not a call to it: importing the runner (multiprocessing, rich.progress) would slow
    every command's start-up.
    """
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cpus = os.cpu_count() or 1
    return f"Worker processes (default: the CPUs available, {cpus} here{more})."


DEVICE_HELP = (
    "Warp device for --physics warp: cpu or cuda (default: $MJTESTBED_DEVICE, else cuda if "
    "present, else cpu)."
)
"""Help of a ``--device`` option (:func:`mjtestbed.physics.warp_device.resolve_device`)."""


SET_HELP = (
    "Config override dotted.key=value, repeatable (default: none); the value is read as TOML "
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
    "by the ZeroMQ endpoint it must connect to). It drives every episode in lockstep "
    "(default: none: the config's built-in SUT)."
)
SUT_ENDPOINT_HELP = (
    "Bind this ZeroMQ endpoint (e.g. tcp://127.0.0.1:5600) and wait for an already-running "
    "external SUT to connect (one worker; default: none: the config's built-in SUT)."
)
SUT_DEADLINE_HELP = "Wall-clock seconds an external SUT may take per command."
SUT_CONNECT_HELP = "Seconds to wait for an external SUT to connect."
SUT_SPIN_US = 500.0
"""Default of ``--sut-spin-us`` (``SutLink.spin_s`` in µs)."""
SUT_SPIN_HELP = (
    "Microseconds each wait for an external SUT's command may poll without sleeping before it "
    "sleeps (0: sleep at once). Cuts the lockstep round trip of a fast SUT; adaptive: off while "
    "the load average reaches the cores, and after spins that rarely caught the reply."
)

SUT_START_HELP = (
    "Seconds an external SUT may take to plan after an episode_start, before it answers ready."
)
FAIL_ON_FAULT_HELP = (
    "Exit with status 4 when an episode ended SUT_FAULT (after writing every output), so a CI "
    "job fails without parsing the outcome."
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
SutStartOption = Annotated[float, typer.Option("--sut-start-timeout", help=SUT_START_HELP)]
"""``--sut-start-timeout`` as a Typer parameter type (default 30.0)."""
FailOnFaultOption = Annotated[bool, typer.Option("--fail-on-fault", help=FAIL_ON_FAULT_HELP)]
"""``--fail-on-fault`` as a Typer parameter type (default False)."""


def sut_link_of(
    sut_cmd: str | None,
    sut_endpoint: str | None,
    deadline_s: float,
    connect_timeout_s: float,
    spin_us: float = SUT_SPIN_US,
    *,
    sut: str | None = None,
    start_timeout_s: float = 30.0,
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
        start_timeout_s=start_timeout_s,
        spin_s=spin_us / 1e6,
    )


DEPRECATED_BACKEND_HELP = "Deprecated spelling of --physics (removed in the next release)."


def physics_flag(physics: str | None, backend: str | None) -> str | None:
    """``--physics``, or the deprecated ``--backend`` that meant the same (with a warning line).

    ``--backend`` names the executor (local, ray) on ``experiment`` and ``campaign``; where it
    named the physics, ``--physics`` replaces it, and the old spelling works for one release.

    Raises:
        ConfigError: both given, with different values.
    """
    if backend is None:
        return physics
    if physics is not None and physics != backend:
        raise ConfigError(f"--physics {physics} and --backend {backend} disagree: give --physics")
    Console(stderr=True, soft_wrap=True).print(
        f"warning: --backend is deprecated here (it names the physics): use --physics {backend}; "
        "--backend will be removed in the next release",
        highlight=False,
        markup=False,
    )
    return backend


def exit_on_sut_faults(outcomes: Iterable[str], fail_on_fault: bool) -> None:
    """With ``--fail-on-fault``, exit 4 when any episode outcome is ``SUT_FAULT`` (one line why).

    Raises:
        typer.Exit: status :data:`~mjtestbed.runtime.resources.EXIT_SUT_FAULT`.
    """
    from mjtestbed.runtime.resources import EXIT_SUT_FAULT

    faults = sum(o == "SUT_FAULT" for o in outcomes)
    if fail_on_fault and faults:
        Console(stderr=True, soft_wrap=True).print(
            f"[bold red]error:[/] {faults} episode(s) ended SUT_FAULT (--fail-on-fault)",
            highlight=False,
        )
        raise typer.Exit(EXIT_SUT_FAULT)


TERRAIN_FILE_HELP = (
    "A DEM (GeoTIFF, DTED, SRTM .hgt) or heightmap file whose AO replaces the config's terrain "
    "(default: none: the config's terrain)."
)
BBOX_HELP = (
    "The AO cut from --terrain-file: W,S,E,N in WGS-84 lon/lat degrees (or in the file's CRS "
    "with --bbox-crs file); read windowed, only these pixels (default: none: the whole file)."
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


_HELD: dict[Path, contextlib.ExitStack] = {}
"""The output folders this process holds, by resolved path (see :func:`hold_output_folder`)."""


def hold_output_folder(folder: Path | str, holder: str, *, flag: str = "--out") -> Path:
    """Lock ``folder`` for ``holder`` (``"experiment b"``) for the rest of this command.

    A command is one process: the lock (:func:`mjtestbed.experiments.lock.output_folder`) goes
    when the process ends, however it ends. A later command of the same process (a test's
    ``CliRunner``) on the same folder takes it over.

    Raises:
        ResourceError: another run holds the folder, or it cannot be written.
        ConfigError: it holds the output of another command.
    """
    from mjtestbed.experiments.lock import output_folder

    key = Path(folder).resolve()
    previous = _HELD.pop(key, None)
    if previous is not None:
        previous.close()
    stack = contextlib.ExitStack()
    path = stack.enter_context(output_folder(folder, holder, flag=flag))
    _HELD[key] = stack
    return path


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


RETRY_ERRORS_HELP = (
    "With --resume: run the ERROR rows (episodes that raised) of the earlier run again; without "
    "it they are kept as they are."
)
"""Help text of ``--retry-errors``."""


def check_retry(retry_errors: bool, resume: bool) -> None:
    """``--retry-errors`` reruns rows of a run being resumed, so it needs ``--resume``.

    Raises:
        ConfigError: ``--retry-errors`` without ``--resume``.
    """
    if retry_errors and not resume:
        raise ConfigError("--retry-errors reruns the ERROR rows of an earlier run: add --resume")


def exit_if_errors(
    errors: list[dict[str, Any]],
    out_dir: Path | str,
    what: str = "episode",
    log: Path | str | None = None,
) -> None:
    """End a sweep that finished with ERROR rows: one line naming them, exit status 3.

    Args:
        errors: the sweep's ERROR rows (``runner.error_rows``); nothing happens when empty.
        out_dir: the run's folder (its ``errors.log`` holds the tracebacks).
        what: the noun of a row (``episode``, ``case``, ``run``).
        log: where the tracebacks are, when not ``out_dir/errors.log`` (e.g. one log a part).
    """
    from mjtestbed.runtime.resources import EXIT_FINISHED_WITH_ERRORS

    if not errors:
        return
    keys = ", ".join(e["key"] for e in errors[:3]) + (", ..." if len(errors) > 3 else "")
    where = log or Path(out_dir) / "errors.log"
    Console(stderr=True, soft_wrap=True).print(
        f"[yellow]finished with errors:[/] {len(errors)} {what}(s) raised ({keys}); they are "
        f"ERROR rows, excluded from the results; tracebacks in {where}; "
        "rerun them with --resume --retry-errors",
        highlight=False,
    )
    raise typer.Exit(EXIT_FINISHED_WITH_ERRORS)
