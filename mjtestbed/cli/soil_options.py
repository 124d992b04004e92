"""The soil options of ``terrain analyze`` (``--soil-climate``, ``--soil-file``, ...) and the
soil-aware analysis they ask for."""

from __future__ import annotations

from pathlib import Path

import typer

from mjtestbed.errors import ConfigError

CLIMATE = typer.Option(
    None,
    "--soil-climate",
    help="Soil layer climate: arid, temperate or wet (the table's climates); 'paper' or absent: "
    "no soil, the slope-only classes. Default temperate when another --soil-* option is given.",
)
FILE = typer.Option(
    None,
    "--soil-file",
    help="GeoTIFF of soil classes in the DEM's CRS covering its extent (default: none: "
    "procedural soil from the terrain's seed, unless --soil-texture).",
)
LOOKUP = typer.Option(
    None,
    "--soil-lookup",
    help="TOML \\[codes] table mapping --soil-file values to USCS types (default: none: the "
    "values are the soil table's codes).",
)
TEXTURE = typer.Option(
    None,
    "--soil-texture",
    help="SAND,SILT,CLAY GeoTIFFs (g/kg, SoilGrids), classified to USCS (default: none).",
)
TABLE = typer.Option(None, "--soil-table", help="Soil table TOML (default terrain/soil/uscs.toml).")
RAIN = typer.Option(
    None,
    "--soil-rain",
    help="MM_PER_H,HOURS: rain on the initial moisture before classifying (e.g. 10,8; "
    "default: none: no rain).",
)


def wants_soil(climate, soil_file, lookup, texture, table, rain) -> bool:
    """True when any soil option asks for a layer (and the climate is not ``paper``)."""
    if climate == "paper":
        if any(v is not None for v in (soil_file, lookup, texture, table, rain)):
            raise ConfigError(
                "--soil-climate paper means no soil layer; drop the other --soil-* options"
            )
        return False
    return any(v is not None for v in (climate, soil_file, lookup, texture, table, rain))


def soil_spec(climate, soil_file, lookup, texture, table, rain):
    """The :class:`~mjtestbed.terrain.soil.spec.SoilSpec` the options ask for, or None.

    Raises:
        ConfigError: a contradictory set, or a malformed --soil-texture or --soil-rain.
    """
    if not wants_soil(climate, soil_file, lookup, texture, table, rain):
        return None
    from pydantic import ValidationError

    from mjtestbed.terrain.soil.spec import SoilSpec

    tex = None
    if texture is not None:
        tex = tuple(p.strip() for p in texture.split(","))
        if len(tex) != 3 or not all(tex):
            raise ConfigError(f"--soil-texture={texture!r} must be three paths SAND,SILT,CLAY")
    rate = hours = 0.0
    if rain is not None:
        try:
            rate, hours = (float(v) for v in rain.split(","))
        except ValueError:
            raise ConfigError(f"--soil-rain={rain!r} must be MM_PER_H,HOURS") from None
        if not (0.0 <= rate < float("inf") and 0.0 <= hours < float("inf")):
            raise ConfigError(f"--soil-rain={rain!r}: rate and hours must be finite and >= 0")
    try:
        return SoilSpec(
            climate=climate or "temperate",
            file=None if soil_file is None else str(soil_file),
            lookup=None if lookup is None else str(lookup),
            texture=tex,
            table=None if table is None else str(table),
            rain_mm_h=rate,
            rain_h=hours,
        )
    except ValidationError as exc:
        raise ConfigError(
            "--soil-*: " + exc.errors()[0]["msg"].removeprefix("Value error, ")
        ) from None


def soil_overrides(climate, soil_file, lookup, texture, table, rain) -> dict:
    """The dotted-key episode override the options ask for: ``{"terrain.soil": ...}`` (None
    for ``--soil-climate paper``), or ``{}`` without any soil option."""
    spec = soil_spec(climate, soil_file, lookup, texture, table, rain)
    if spec is None and climate != "paper":
        return {}
    return {
        "terrain.soil": None if spec is None else spec.model_dump(mode="json", exclude_none=True)
    }


def fixed_soil_keys(climate, soil_file, lookup, texture, table, rain) -> list[str]:
    """The ``terrain.soil.*`` keys the given options set (to refuse a scenario space that
    searches one of them: the option would silently lose to the sampled value)."""
    fields = {
        "climate": climate,
        "file": soil_file,
        "lookup": lookup,
        "texture": texture,
        "table": table,
        "rain_mm_h": rain,
        "rain_h": rain,
    }
    return [f"terrain.soil.{k}" for k, v in fields.items() if v is not None]


def with_soil(
    result, source: Path | None, seed: int, climate, soil_file, lookup, texture, table, rain
):
    """``result`` with soil-aware classes built from the options (or ``result`` unchanged)."""
    spec = soil_spec(climate, soil_file, lookup, texture, table, rain)
    if spec is None:
        return result
    from mjtestbed.terrain.soil.spec import dem_label, soil_analysis

    return soil_analysis(result, spec, seed, dem_name=dem_label(source))


def write_outputs(result, out_dir: Path) -> list[Path]:
    """The soil rasters and ``soil.png`` of a soil-aware result (none without soil)."""
    if result.soil is None:
        return []
    from mjtestbed.terrain.soil.raster import write_soil_outputs

    return write_soil_outputs(result, out_dir)


def table_rows(summary: dict) -> list[tuple[str, str]]:
    """Rows of the terminal table for the ``soil`` summary (none without soil)."""
    soil = summary.get("soil")
    if soil is None:
        return []
    v = soil["vehicle"]
    rows = [
        ("soil", f"{soil['source']}, climate {soil['climate']}"),
        (
            "vehicle NRMM",
            f"MI {v['mobility_index']:.1f}  VCI1 {v['vci1']:.1f}  VCI50 {v['vci50']:.1f}",
        ),
        ("wetness", f"mean {soil['wetness']['mean']:.2f}  p95 {soil['wetness']['p95']:.2f}"),
    ]
    for cause, frac in soil["no_go_by_cause"].items():
        rows.append((f"NO_GO by {cause}", f"{100 * frac:.2f} %"))
    return rows
