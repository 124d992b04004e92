"""``mjtestbed vehicle``: self-checks of the tracked vehicle's traction limit."""

from __future__ import annotations

import json

import typer

app = typer.Typer(
    help="Self-checks of the tracked vehicle: ramp climbs and gradeability.", no_args_is_help=True
)


def register(root: typer.Typer) -> None:
    """Attach ``mjtestbed vehicle ...`` and ``mjtestbed scene ...`` to the root app."""
    from mjtestbed.cli import scene as scene_cli

    root.add_typer(app, name="vehicle")
    root.add_typer(scene_cli.app, name="scene")


_SLOPE_MAX = typer.Option(
    30.0, "--slope-max-deg", help="θ_max in degrees: sets μ = tan θ_max on wheels and terrain."
)
_SPEED = typer.Option(2.0, "--speed", min=0.1, help="Commanded track speed in m/s.")
_DURATION = typer.Option(8.0, "--duration", min=1.0, help="Drive time on the ramp in seconds.")
_JSON = typer.Option(False, "--json", help="Print one JSON object instead of text.")


@app.command()
def climb(
    slope_deg: float = typer.Option(..., "--slope-deg", help="Ramp slope in degrees."),
    slope_max_deg: float = _SLOPE_MAX,
    speed: float = _SPEED,
    duration: float = _DURATION,
    as_json: bool = _JSON,
) -> None:
    """Drive up a planar ramp of SLOPE degrees from rest; report whether it climbed."""
    from mjtestbed.physics import VehicleConfig
    from mjtestbed.physics.climb import climb as run_climb

    vehicle = VehicleConfig(slope_max_deg=slope_max_deg)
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


@app.command()
def gradeability(
    slope_max_deg: float = _SLOPE_MAX,
    tol_deg: float = typer.Option(0.25, "--tol-deg", min=0.01, help="Bisection tolerance (°)."),
    as_json: bool = _JSON,
) -> None:
    """Bisect the steepest ramp the vehicle climbs (target: θ_max within ±2°)."""
    from mjtestbed.physics import VehicleConfig
    from mjtestbed.physics.climb import gradeability as run_gradeability

    vehicle = VehicleConfig(slope_max_deg=slope_max_deg)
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
