"""``mjtestbed scene``: export a terrain as a MuJoCo scene that loads alone."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from mjtestbed.cli.options import CELL_SIZE_HELP, PRESET_SIZE_HELP, Z_RANGE_HELP, preset_help
from mjtestbed.errors import ConfigError
from mjtestbed.runtime.resources import prepare_output

app = typer.Typer(help="MuJoCo scenes built from terrain.", no_args_is_help=True)

_SOURCE = typer.Argument(
    None, help="Heightmap file (.png with sidecar or --z-range, .npy, .tif, .dt0/1/2, .hgt)."
)
_OUT = typer.Option(..., "--out", help="Folder to write scene.xml and the heightmap to.")


@app.command("export", epilog="Example: mjtestbed scene export --preset small_test --out out/scene")
def export(
    source: Path | None = _SOURCE,
    out: Path = _OUT,
    preset: str | None = typer.Option(
        None, "--preset", help=preset_help("Generate this terrain preset", "none: read SOURCE")
    ),
    seed: int = typer.Option(0, "--seed", min=0, help="Seed of the preset."),
    size: int | None = typer.Option(None, "--size", min=2, help=PRESET_SIZE_HELP),
    z_range: str | None = typer.Option(None, "--z-range", help=Z_RANGE_HELP),
    cell_size: float | None = typer.Option(None, "--cell-size", help=CELL_SIZE_HELP),
    physics_cell: float | None = typer.Option(
        None,
        "--physics-cell",
        help="Resample to about this cell size (m, > 0; adjusted to tile the extent) for physics "
        "(default: none: the map's own cells).",
    ),
    slope_max_deg: float = typer.Option(
        30.0, "--slope-max-deg", help="θ_max (°): friction μ = tan θ_max on terrain and wheels."
    ),
    vehicle: bool = typer.Option(
        True, "--vehicle/--no-vehicle", help="Place one vehicle at the map centre."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print heightmap.json to stdout."),
) -> None:
    """Write DIR/scene.xml (+ terrain.bin), DIR/heightmap.npy and DIR/heightmap.json."""
    from mjtestbed.cli.options import model_from_flags, positive_flag
    from mjtestbed.physics import PhysicsConfig, VehicleConfig
    from mjtestbed.physics.export import export_scene

    if (source is None) == (preset is None):
        raise ConfigError("give exactly one of SOURCE (a heightmap file) or --preset NAME")
    positive_flag(cell_size, "--cell-size")
    positive_flag(physics_cell, "--physics-cell")
    vehicle_cfg = model_from_flags(
        VehicleConfig, {"slope_max_deg": slope_max_deg}, {"slope_max_deg": "--slope-max-deg"}
    )
    physics_cfg = model_from_flags(
        PhysicsConfig,
        {"physics_cell_size_m": physics_cell},
        {"physics_cell_size_m": "--physics-cell"},
    )
    prepare_output(out, flag="--out", folder=True)
    if source is not None:
        from mjtestbed.terrain.io import read_heightmap

        zr = None
        if z_range is not None:
            try:
                zr = tuple(float(v) for v in z_range.split(","))
            except ValueError as exc:
                raise ConfigError(f"--z-range={z_range!r} must be ZMIN,ZMAX in metres") from exc
            if len(zr) != 2:
                raise ConfigError(f"--z-range={z_range!r} must be ZMIN,ZMAX in metres")
        hm = read_heightmap(source, z_range=zr, cell_size_m=cell_size)
        note = str(source)
    else:
        from mjtestbed.terrain.presets import generate_preset

        hm = generate_preset(preset, seed=seed, size=size)
        note = f"preset {preset} seed {seed} size {size}"
    meta = export_scene(
        hm,
        out,
        spawns=None if vehicle else [],
        vehicle=vehicle_cfg,
        config=physics_cfg,
        source=note,
    )
    if as_json:
        typer.echo(json.dumps(meta))
        return
    typer.echo(
        f"wrote {out}/scene.xml ({meta['rows']} x {meta['cols']} hfield, "
        f"{meta['dx_m']:g} x {meta['dy_m']:g} m cells, {meta['vehicles']} vehicle(s)); "
        f"view with: python -m mujoco.viewer --mjcf {out}/scene.xml"
    )
