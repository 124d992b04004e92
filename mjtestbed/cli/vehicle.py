"""``mjtestbed vehicle``: self-checks of the tracked vehicle's traction limit."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from mjtestbed.cli.options import model_from_flags
from mjtestbed.errors import ConfigError
from mjtestbed.runtime.resources import prepare_output

app = typer.Typer(
    help="Self-checks of the tracked vehicle: ramp climbs and gradeability.", no_args_is_help=True
)


def register(root: typer.Typer) -> None:
    """Attach ``mjtestbed vehicle ...`` to the root app."""
    root.add_typer(app, name="vehicle")


_SLOPE_MAX = typer.Option(
    None,
    "--slope-max-deg",
    help="θ_max in degrees (default 30, or the config's): μ = tan(θ_max + traction margin) on "
    "wheels and terrain.",
)
_CONFIG = typer.Option(
    None,
    "--config",
    help="TOML file whose \\[vehicle] table is a VehicleConfig, a platform (default: none: the "
    "built-in M113-class carrier).",
)


def _vehicle(config: Path | None, slope_max_deg: float | None):
    """The VehicleConfig from --config and --slope-max-deg (the flag wins)."""
    from mjtestbed.physics import VehicleConfig, load_config

    base = load_config(VehicleConfig, config, table="vehicle") if config else VehicleConfig()
    if slope_max_deg is None:
        return base
    return model_from_flags(
        VehicleConfig,
        {**base.model_dump(), "slope_max_deg": slope_max_deg},
        {"slope_max_deg": "--slope-max-deg"},
    )


_SPEED = typer.Option(2.0, "--speed", min=0.1, help="Commanded track speed in m/s.")
_DURATION = typer.Option(8.0, "--duration", min=1.0, help="Drive time on the ramp in seconds.")
_JSON = typer.Option(False, "--json", help="Print one JSON object instead of text.")
_OUT_DIR = typer.Option(
    None,
    "--out",
    help="Output folder: limits.json and the mobility table mobility.toml (a path ending in "
    ".json writes only the limits there, as before; default: none: print the limits only).",
)


@app.command(epilog="Example: mjtestbed vehicle climb --slope-deg 25")
def climb(
    slope_deg: float = typer.Option(..., "--slope-deg", help="Ramp slope in degrees."),
    slope_max_deg: float | None = _SLOPE_MAX,
    config: Path | None = _CONFIG,
    speed: float = _SPEED,
    duration: float = _DURATION,
    as_json: bool = _JSON,
) -> None:
    """Drive up a planar ramp of SLOPE degrees from rest; report whether it climbed."""
    from mjtestbed.physics.climb import climb as run_climb

    vehicle = _vehicle(config, slope_max_deg)
    slope_max_deg = vehicle.slope_max_deg
    r = run_climb(slope_deg, vehicle=vehicle, speed_mps=speed, duration_s=duration)
    out = {
        "climbed": r.climbed,
        "distance_m": round(r.distance_m, 3),
        "mean_slip": round(r.mean_slip, 4),
        "max_pitch_deg": round(r.max_pitch_deg, 2),
        "slope_deg": r.slope_deg,
        "slope_max_deg": slope_max_deg,
        "duration_s": r.duration_s,
        "command_mps": r.command_mps,
    }
    if as_json:
        typer.echo(json.dumps(out))
        return
    verdict = "climbed" if r.climbed else "did NOT climb"
    typer.echo(
        f"{r.slope_deg:g}° ramp (θ_max {slope_max_deg:g}°, μ {vehicle.friction:.4f}): {verdict}; "
        f"{r.distance_m:.2f} m up-slope in {r.duration_s:g} s at {speed:g} m/s, mean slip "
        f"{r.mean_slip:.3f}, max pitch {r.max_pitch_deg:.1f}°"
    )


@app.command(epilog="Example: mjtestbed vehicle gradeability --tol-deg 1")
def gradeability(
    slope_max_deg: float | None = _SLOPE_MAX,
    config: Path | None = _CONFIG,
    tol_deg: float = typer.Option(0.25, "--tol-deg", min=0.01, help="Bisection tolerance (°)."),
    as_json: bool = _JSON,
) -> None:
    """Bisect the steepest ramp the vehicle climbs (target: θ_max to θ_max + 2°)."""
    from mjtestbed.physics.climb import gradeability as run_gradeability

    vehicle = _vehicle(config, slope_max_deg)
    slope_max_deg = vehicle.slope_max_deg
    res = run_gradeability(vehicle=vehicle, tol_deg=tol_deg)
    out = {k: res[k] for k in ("max_climbable_deg", "slope_max_deg", "error_deg", "friction")}
    out["within_2_deg"] = abs(res["error_deg"]) <= 2.0
    out["trials"] = len(res["trials"])
    if as_json:
        typer.echo(json.dumps(out))
        return
    typer.echo(
        f"max climbable slope {out['max_climbable_deg']:.2f}° (θ_max {slope_max_deg:g}°, "
        f"error {out['error_deg']:+.2f}°, {out['trials']} ramp runs)"
    )


@app.command(
    epilog="Example: mjtestbed vehicle characterize --no-limits --grid quick --out out/mobility"
)
def characterize(
    slope_max_deg: float | None = _SLOPE_MAX,
    config: Path | None = _CONFIG,
    traction_margin_deg: float | None = typer.Option(
        None,
        "--traction-margin-deg",
        help="Friction angle above θ_max in degrees (default 2, or the config's).",
    ),
    speed: float = typer.Option(3.0, "--speed", min=0.1, help="Commanded speed in m/s."),
    tol_deg: float = typer.Option(0.25, "--tol-deg", min=0.01, help="Bisection tolerance (°)."),
    out: Path | None = _OUT_DIR,
    limits: bool = typer.Option(
        True, "--limits/--no-limits", help="Bisect the limits by heading (~2 min)."
    ),
    grid: str = typer.Option(
        "full",
        "--grid",
        help="Mobility table grid with --out DIR: full (the shipped table's 270 drives and "
        "40 turns, ~10 min a worker) or quick (4 short drives and 2 turns, a smoke check).",
    ),
    workers: int = typer.Option(1, "--workers", min=1, help="Processes for the table drives."),
    as_json: bool = _JSON,
) -> None:
    """Limits by heading on tilted planes (drive, hold, rollover) and the mobility table.

    With ``--out DIR`` it also measures the mobility table (steady speed, stall and slide,
    slip, fuel per metre by grade along the heading, side slope and command) that the
    kinematic twin reads, and writes it to DIR/mobility.toml (models/tracked_vehicle/mobility.md
    describes its fields).
    """
    from mjtestbed.physics import VehicleConfig
    from mjtestbed.physics.characterize import characterize as run_characterize

    vehicle = _vehicle(config, slope_max_deg)
    if traction_margin_deg is not None:
        vehicle = model_from_flags(
            VehicleConfig,
            {**vehicle.model_dump(), "traction_margin_deg": traction_margin_deg},
            {"traction_margin_deg": "--traction-margin-deg"},
        )
    if grid not in _GRIDS:
        raise ConfigError(f"--grid={grid!r} is not one of {', '.join(_GRIDS)}")
    as_dir = out is not None and out.suffix.lower() != ".json"
    if not limits and not as_dir:
        raise ConfigError("--no-limits needs --out DIR (the mobility table is all it writes)")
    if out is not None:
        prepare_output(out, flag="--out", folder=as_dir)
    res = run_characterize(vehicle=vehicle, tol_deg=tol_deg, speed_mps=speed) if limits else {}
    if as_dir:
        _write_table(out, vehicle, grid, workers, res)  # type: ignore[arg-type]
    text = json.dumps(res, indent=2)
    if out is not None and not as_dir:
        out.write_text(text + "\n")
    if not limits:
        return
    if as_json:
        typer.echo(text)
        return

    def deg(v: float | None) -> str:
        return "none" if v is None else f"{v:.2f}°"

    typer.echo(
        f"θ_max {res['slope_max_deg']:g}°, friction angle {res['friction_angle_deg']:g}° "
        f"(μ {res['friction']:.4f}), {speed:g} m/s"
    )
    typer.echo("heading from fall line | steepest plane driven without a stop")
    for h, v in res["drive_limit_deg"].items():
        typer.echo(f"{h:>6}° | {deg(v)}")
    holds = ", ".join(f"{h}°: {deg(v)}" for h, v in res["hold_limit_deg"].items())
    typer.echo(f"braked hold (no slide): {holds}")
    typer.echo(
        f"every heading: {deg(res['all_headings_limit_deg'])}; rollover on a side slope: "
        f"{deg(res['rollover_deg'])}"
    )


_GRIDS = ("full", "quick")


def _grid_axes(grid: str) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
    from mjtestbed.physics import characterize as ch

    if grid == "quick":
        return (-20.0, 0.0, 15.0, 33.0), (0.0,), (3.0,)
    return ch.TABLE_GRADES_DEG, ch.TABLE_SIDES_DEG, ch.TABLE_COMMANDS_MPS


def _write_table(out: Path, vehicle, grid: str, workers: int, limits: dict) -> None:
    """Measure the mobility table on ``grid`` and write limits.json and mobility.toml."""
    import shlex
    import sys

    from rich.progress import Progress

    from mjtestbed.physics.characterize import (
        TABLE_DURATION_S,
        measure_grid,
        measure_turning,
        table_from_cells,
    )
    from mjtestbed.physics.characterize import TURN_SPEEDS_MPS as TURN_SPEEDS
    from mjtestbed.physics.characterize import TURN_YAW_RPS as TURN_YAWS

    grades, sides, commands = _grid_axes(grid)
    out.mkdir(parents=True, exist_ok=True)
    cmd = "mjtestbed " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    n = len(grades) * len(sides) * len(commands)
    with Progress(transient=True, disable=not sys.stderr.isatty()) as bar:
        task = bar.add_task("mobility table", total=n)
        cells = measure_grid(
            grades,
            sides,
            commands,
            vehicle=vehicle,
            workers=workers,
            progress=lambda: bar.advance(task),
            duration_s=4.0 if grid == "quick" else TABLE_DURATION_S,
        )
    turns = measure_turning(
        (0.0,) if grid == "quick" else TURN_SPEEDS,
        (0.2, 0.8) if grid == "quick" else TURN_YAWS,
        vehicle=vehicle,
        workers=workers,
    )
    # the raw drives first: a table that breaks a rule still leaves its measurements
    (out / "cells.json").write_text(json.dumps({"cells": cells, "turns": turns}, indent=1) + "\n")
    table = table_from_cells(cells, turns, vehicle=vehicle, generated_by=cmd)
    table.write(out / "mobility.toml")
    if limits:
        (out / "limits.json").write_text(json.dumps(limits, indent=2) + "\n")
    typer.echo(
        f"wrote {out / 'mobility.toml'} ({n} drives; gradeability on the table "
        f"{table.gradeability_deg():g}°)",
        err=True,
    )
