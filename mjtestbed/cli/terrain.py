"""``mjtestbed terrain``: generate, analyze and sample terrain."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import typer

from mjtestbed.cli import soil_options as soil_opt
from mjtestbed.cli.options import (
    BBOX_CRS_HELP,
    CELL_SIZE_HELP,
    PRESET_SIZE_HELP,
    Z_RANGE_HELP,
    preset_help,
)
from mjtestbed.errors import ConfigError
from mjtestbed.runtime.resources import prepare_output

app = typer.Typer(help="Generate, analyze and sample terrain.", no_args_is_help=True)

CLASS_COLOURS_RGB = {
    "NO_GO": (200, 30, 30),  # red
    "KEY_TERRAIN": (255, 196, 0),  # gold
    "MOBILITY_CORRIDOR": (40, 160, 60),  # green
}
"""Colours of the class PNG (paper Figure 2 style)."""

# Shared options ------------------------------------------------------------------------------
_SOURCE = typer.Argument(
    None, help="Heightmap file: .png (with sidecar or --z-range), .npy, .tif, .dt0/1/2, .hgt."
)
_PRESET = typer.Option(
    None,
    "--preset",
    help=preset_help("Generate this preset instead of reading a file", "none: read SOURCE"),
)
_SEED = typer.Option(0, "--seed", min=0, help="Seed of the preset (and of the sampler).")
_SIZE = typer.Option(None, "--size", min=2, help=PRESET_SIZE_HELP)
_BBOX = typer.Option(
    None,
    "--bbox",
    help="Crop W,S,E,N: WGS-84 lon/lat degrees (as on episode run and experiment), or in the "
    "map's own coordinates (a preset's or PNG's metres, a file's CRS) with --bbox-crs file "
    "(default: none: the whole map).",
)
_BBOX_CRS = typer.Option("lonlat", "--bbox-crs", help=BBOX_CRS_HELP)
_WINDOW = typer.Option(
    None,
    "--window",
    help="Pixel crop ROW0,COL0,ROWS,COLS, after --bbox (default: none: the whole map).",
)
_ZRANGE = typer.Option(None, "--z-range", help=Z_RANGE_HELP)
_CELL = typer.Option(None, "--cell-size", help=CELL_SIZE_HELP)
_RESAMPLE = typer.Option(
    None,
    "--resample",
    help="Resample to about this cell size (m, > 0), adjusted so whole cells tile the extent "
    "(default: none: the map's own cells).",
)
_METHOD = typer.Option("central", "--method", help="Slope method: central or horn.")
_SLOPE_MAX = typer.Option(30.0, "--slope-max", help="θ_max in degrees: steeper is NO_GO.")
_KEY_P = typer.Option(80.0, "--key-percentile", help="Key terrain: traversable and E ≥ P_k.")

_GEN_OUT = typer.Option(..., "--out", help="Output .png (16-bit + sidecar), .tif or .npy.")
_ANALYZE_OUT = typer.Option(
    None,
    "--out",
    help="Write slope_deg.tif, classes.tif, classes.png, summary.json here (default: none: "
    "print only).",
)
_CLASSES = typer.Option(
    ["MOBILITY_CORRIDOR", "KEY_TERRAIN"],
    "--classes",
    help="Classes to draw from (repeat or comma-separate): NO_GO, KEY_TERRAIN, MOBILITY_CORRIDOR.",
)


def _floats(text: str | None, n: int, flag: str) -> tuple[float, ...] | None:
    if text is None:
        return None
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError as exc:
        raise ConfigError(f"{flag}={text!r} must be {n} comma-separated numbers") from exc
    if len(vals) != n:
        raise ConfigError(f"{flag}={text!r} must be {n} comma-separated numbers")
    return vals


def _load(
    source: Path | None,
    preset: str | None,
    seed: int,
    size: int | None,
    bbox: str | None,
    window: str | None,
    z_range: str | None,
    cell_size: float | None,
    resample: float | None,
    bbox_crs: str = "lonlat",
):
    """The heightmap named by SOURCE or --preset, cropped and resampled as asked."""
    from mjtestbed.cli.options import positive_flag
    from mjtestbed.terrain.io import parse_bbox, read_heightmap
    from mjtestbed.terrain.presets import generate_preset

    if (source is None) == (preset is None):
        raise ConfigError("give exactly one of SOURCE (a heightmap file) or --preset NAME")
    positive_flag(cell_size, "--cell-size")
    positive_flag(resample, "--resample")
    win = _floats(window, 4, "--window")
    win_i = tuple(int(v) for v in win) if win else None
    box = parse_bbox(bbox) if bbox else None
    if box is not None:
        box = _bbox_in_map_crs(box, bbox_crs, source, preset)
    if source is not None:
        return read_heightmap(
            source,
            z_range=_floats(z_range, 2, "--z-range"),
            bbox=box,
            window=win_i,
            cell_size_m=cell_size,
            resample_m=resample,
        )
    hm = generate_preset(preset, seed=seed, size=size)
    if box is not None:
        from mjtestbed.terrain.io import crop_heightmap

        hm = crop_heightmap(hm, box)
    if win_i is not None:
        hm = hm.window(*win_i)
    if resample is not None:
        hm = hm.resample(resample)
    return hm


def _bbox_in_map_crs(box, bbox_crs: str, source: Path | None, preset: str | None):
    """``--bbox`` in the coordinates the map is read in (``--bbox-crs`` lonlat or file)."""
    from mjtestbed.errors import TerrainError
    from mjtestbed.terrain.ao import bbox_in_file_crs

    if bbox_crs not in ("lonlat", "file"):
        raise ConfigError(f"--bbox-crs={bbox_crs!r} is not one of lonlat, file")
    crs = None
    if source is not None and source.suffix.lower() not in (".png", ".npy"):
        import rasterio
        from rasterio.errors import RasterioError

        try:
            with rasterio.open(source) as src:
                crs = src.crs
        except RasterioError:
            pass  # reading the map names what is wrong with the file
    name = source.name if source is not None else f"preset {preset}"
    try:
        return bbox_in_file_crs(box, bbox_crs, crs, name, field="--bbox-crs")
    except TerrainError as exc:
        text = str(exc).replace("--bbox-crs='file'", "--bbox-crs file")
        raise ConfigError(
            text.replace("--bbox-crs='lonlat'", "--bbox (lon/lat: --bbox-crs lonlat)")
        ) from None


def _print_json(obj: object) -> None:
    sys.stdout.write(json.dumps(obj) + "\n")
    sys.stdout.flush()


# generate ------------------------------------------------------------------------------------
@app.command(
    epilog="Example: mjtestbed terrain generate --preset rolling --seed 7 --out out/map.tif"
)
def generate(
    preset: str = typer.Option(..., "--preset", help=preset_help("The preset to generate")),
    out: Path = _GEN_OUT,
    seed: int = _SEED,
    size: int | None = _SIZE,
    bit_depth: int = typer.Option(16, "--bit-depth", help="PNG bit depth: 8 or 16."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object to stdout."),
) -> None:
    """Generate a preset heightmap and write it (PNG16 + JSON sidecar, GeoTIFF or npy)."""
    from mjtestbed.terrain.io import sidecar_path, write_heightmap
    from mjtestbed.terrain.presets import generate_preset

    prepare_output(out, flag="--out")
    hm = generate_preset(preset, seed=seed, size=size)
    path = write_heightmap(hm, out, bit_depth=bit_depth)
    z_min, z_max = hm.valid_range_m
    sidecar = sidecar_path(path) if sidecar_path(path).is_file() else None
    if as_json:
        _print_json(
            {
                "path": str(path),
                "sidecar": None if sidecar is None else str(sidecar),
                "shape": list(hm.shape),
                "cell_size_m": list(hm.cell_size_m),
                "z_range_m": [z_min, z_max],
                "preset": preset,
                "seed": seed,
            }
        )
        return
    extra = f" + {sidecar.name}" if sidecar is not None else ""
    typer.echo(
        f"wrote {path}{extra}: {hm.shape[0]} x {hm.shape[1]} posts, "
        f"{hm.cell_size_m[0]:g} m cells, z {z_min:.2f}..{z_max:.2f} m"
    )


# analyze -------------------------------------------------------------------------------------
@app.command(
    epilog="Example: mjtestbed terrain analyze --preset high_relief --seed 7 --out out/terrain"
)
def analyze(
    source: Path | None = _SOURCE,
    preset: str | None = _PRESET,
    seed: int = _SEED,
    size: int | None = _SIZE,
    method: str = _METHOD,
    slope_max: float = _SLOPE_MAX,
    key_percentile: float = _KEY_P,
    bbox: str | None = _BBOX,
    bbox_crs: str = _BBOX_CRS,
    window: str | None = _WINDOW,
    z_range: str | None = _ZRANGE,
    cell_size: float | None = _CELL,
    resample: float | None = _RESAMPLE,
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object to stdout."),
    out: Path | None = _ANALYZE_OUT,
    soil_climate: str | None = soil_opt.CLIMATE,
    soil_file: Path | None = soil_opt.FILE,
    soil_lookup: Path | None = soil_opt.LOOKUP,
    soil_texture: str | None = soil_opt.TEXTURE,
    soil_table: Path | None = soil_opt.TABLE,
    soil_rain: str | None = soil_opt.RAIN,
) -> None:
    """Slope field, NO_GO / KEY_TERRAIN / MOBILITY_CORRIDOR classes and statistics.

    With a --soil-* option the classes are soil- and moisture-aware (docs/soil.md).
    """
    from mjtestbed.terrain.analysis import analyze as run_analysis

    soils = (soil_climate, soil_file, soil_lookup, soil_texture, soil_table, soil_rain)
    soil_opt.wants_soil(*soils)  # a contradictory --soil-* set fails before any work
    if out is not None:
        prepare_output(out, flag="--out", folder=True)
    hm = _load(source, preset, seed, size, bbox, window, z_range, cell_size, resample, bbox_crs)
    result = soil_opt.with_soil(
        run_analysis(hm, slope_max, key_percentile, method), source, seed, *soils
    )
    summary = result.summary()
    summary["source"] = str(source) if source is not None else f"preset:{preset}"
    if preset is not None:
        summary["seed"] = seed
    if out is not None:
        outputs = write_analysis(result, out, summary) + soil_opt.write_outputs(result, out)
        summary["outputs"] = [str(p) for p in outputs]
    if as_json:
        _print_json(summary)
    else:
        _print_table(summary)


def write_analysis(result, out_dir: Path, summary: dict | None = None) -> list[Path]:
    """Write ``slope_deg.tif`` (float32), ``classes.tif`` (uint8), ``classes.png`` (RGB) and
    ``summary.json`` into ``out_dir``; the rasters share the heightmap's georeferencing."""
    import numpy as np
    import rasterio
    from rasterio.transform import Affine

    out_dir = prepare_output(out_dir, flag="--out", folder=True)
    hm = result.heightmap
    rows, cols = hm.shape
    if hm.transform is not None:
        transform = Affine.from_gdal(*hm.transform)
    else:
        dx, dy = hm.cell_size_m
        x0, y0 = hm.origin_m
        transform = Affine(dx, 0.0, x0 - 0.5 * dx, 0.0, -dy, y0 + (rows - 0.5) * dy)
    common = {"driver": "GTiff", "width": cols, "height": rows, "count": 1}
    common |= {"crs": hm.crs, "transform": transform, "compress": "deflate"}
    paths = [out_dir / "slope_deg.tif", out_dir / "classes.tif", out_dir / "classes.png"]
    slope = result.slope_deg.copy()
    slope[hm.nodata] = np.nan
    with rasterio.open(paths[0], "w", dtype="float32", nodata=float("nan"), **common) as dst:
        dst.write(slope, 1)
    with rasterio.open(paths[1], "w", dtype="uint8", **common) as dst:
        dst.write(result.classes, 1)
    class_figure(result.classes, hm.cell_size_m[0]).save(paths[2])
    summary_path = out_dir / "summary.json"
    summary_path.write_text(json.dumps(summary or result.summary(), indent=2) + "\n", "utf-8")
    return [*paths, summary_path]


def map_scale(classes_shape: tuple[int, int]) -> int:
    """Screen pixels per cell of ``classes.png``: small maps are enlarged to about 512 px."""
    return max(1, min(8, 512 // max(classes_shape)))


def scale_bar_m(width_m: float) -> float:
    """The longest round length (1, 2 or 5 × 10^n m) at most a quarter of ``width_m``."""
    import math

    target = width_m / 4.0
    power = 10.0 ** math.floor(math.log10(target))
    return max(step * power for step in (1.0, 2.0, 5.0) if step * power <= target)


def class_figure(classes, cell_m: float):
    """``classes.png``: the class map, then a legend of the three classes and a scale bar.

    Args:
        classes: ``(rows, cols)`` uint8 :class:`~mjtestbed.enums.TerrainClass` codes, row 0 north.
        cell_m: east-west cell size, m (the scale bar's unit).

    Returns:
        An RGB PIL image: the map at :func:`map_scale` pixels a cell (its top-left
        ``rows·k × cols·k`` pixels, one colour a cell), the legend strip below it.
    """
    import numpy as np
    from PIL import Image, ImageDraw, ImageFont

    from mjtestbed.enums import TerrainClass

    lut = np.zeros((256, 3), np.uint8)
    for tc in TerrainClass:
        lut[int(tc)] = CLASS_COLOURS_RGB[tc.name]
    rows, cols = classes.shape
    k = map_scale(classes.shape)
    picture = Image.fromarray(lut[classes], mode="RGB").resize((cols * k, rows * k), Image.NEAREST)
    font = ImageFont.load_default()
    line = 18  # px a legend line
    width = max(cols * k, 420)
    canvas = Image.new("RGB", (width, rows * k + 3 * line + 8), "white")
    canvas.paste(picture, (0, 0))
    draw = ImageDraw.Draw(canvas)
    y = rows * k + 6
    x = 6
    for tc in (TerrainClass.NO_GO, TerrainClass.KEY_TERRAIN, TerrainClass.MOBILITY_CORRIDOR):
        draw.rectangle((x, y, x + 12, y + 12), fill=CLASS_COLOURS_RGB[tc.name], outline="black")
        draw.text((x + 18, y), tc.name, fill="black", font=font)
        x += 18 + int(draw.textlength(tc.name, font=font)) + 16
    bar_m = scale_bar_m(cols * cell_m)
    bar_px = max(1, round(bar_m / cell_m * k))
    y += line + 4
    draw.rectangle((6, y + 4, 6 + bar_px, y + 8), fill="black")
    label = f"{bar_m:g} m" if bar_m < 1000 else f"{bar_m / 1000:g} km"
    draw.text(
        (12 + bar_px, y), f"{label}   (north up; {cell_m:g} m cells)", fill="black", font=font
    )
    return canvas


def _print_table(summary: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"terrain analysis: {summary['source']}", show_header=False)
    table.add_row("shape", f"{summary['shape'][0]} x {summary['shape'][1]}")
    table.add_row("cell size (m)", "{:.3f} x {:.3f}".format(*summary["cell_size_m"]))
    table.add_row("method", summary["method"])
    table.add_row("nodata", f"{100 * summary['nodata_fraction']:.2f} %")
    for name, frac in summary["fractions"].items():
        table.add_row(name, f"{100 * frac:.2f} %")
    table.add_row(f"C_free (θ ≤ {summary['slope_max_deg']:g}°)", f"{100 * summary['c_free']:.2f} %")
    s = summary["slope_deg"]
    table.add_row(
        "slope (deg)",
        f"mean {s['mean']:.2f}  p50 {s['p50']:.2f}  p95 {s['p95']:.2f}  max {s['max']:.2f}",
    )
    e = summary["elevation_m"]
    table.add_row("elevation (m)", f"{e['min']:.2f} .. {e['max']:.2f}")
    table.add_row(f"P{summary['key_percentile']:g} (m)", f"{summary['key_threshold_m']:.2f}")
    for row in soil_opt.table_rows(summary):
        table.add_row(*row)
    for p in summary.get("outputs", []):
        table.add_row("wrote", p)
    Console().print(table)


# sample --------------------------------------------------------------------------------------
@app.command(epilog="Example: mjtestbed terrain sample --preset small_test --seed 7 --n 5")
def sample(
    source: Path | None = _SOURCE,
    preset: str | None = _PRESET,
    seed: int = _SEED,
    size: int | None = _SIZE,
    n: int = typer.Option(..., "--n", min=0, help="Number of points."),
    classes: list[str] = _CLASSES,
    clearance_m: float = typer.Option(
        0.0, "--clearance-m", min=0.0, help="Minimum clearance from NO_GO and the map edge (m)."
    ),
    uniform: bool = typer.Option(
        False, "--uniform", help="Terrain-blind uniform baseline (Experiment A) instead."
    ),
    method: str = _METHOD,
    slope_max: float = _SLOPE_MAX,
    key_percentile: float = _KEY_P,
    bbox: str | None = _BBOX,
    bbox_crs: str = _BBOX_CRS,
    window: str | None = _WINDOW,
    z_range: str | None = _ZRANGE,
    cell_size: float | None = _CELL,
    resample: float | None = _RESAMPLE,
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object to stdout."),
) -> None:
    """Rejection-free uniform points over the admissible cells (x, y metres, row, col, class).

    The sampler's stream is derived from --seed (SeedSequence spawn key 1), independent of the
    terrain's stream, so the same seed gives the same map and the same points.
    """
    import numpy as np

    from mjtestbed.terrain.analysis import analyze as run_analysis
    from mjtestbed.terrain.sampling import TerrainSampler, uniform_random

    hm = _load(source, preset, seed, size, bbox, window, z_range, cell_size, resample, bbox_crs)
    result = run_analysis(hm, slope_max, key_percentile, method)
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(1,)))
    names = [c.strip() for item in classes for c in item.split(",") if c.strip()]
    if uniform:
        pts = uniform_random(hm, n, rng, analysis=result)
    else:
        pts = TerrainSampler(hm, result, clearance_m=clearance_m).sample(n, names, rng)
    records = pts.to_records()
    if as_json:
        _print_json(
            {
                "source": str(source) if source is not None else f"preset:{preset}",
                "seed": seed,
                "sampler": "uniform" if uniform else "terrain",
                "classes": names,
                "clearance_m": clearance_m,
                "slope_max_deg": slope_max,
                "key_percentile": key_percentile,
                "n": len(records),
                "points": records,
            }
        )
    else:
        for rec in records:
            typer.echo(
                f"{rec['x_m']:.3f}\t{rec['y_m']:.3f}\t{rec['row']}\t{rec['col']}\t{rec['cls']}"
            )
