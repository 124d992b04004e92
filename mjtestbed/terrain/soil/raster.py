"""Soil rasters: a user's class or texture GeoTIFFs aligned with the DEM, and the soil outputs.

A soil raster must be in the DEM's CRS and cover the DEM's extent; it is then resampled to the
DEM's grid (nearest neighbour for classes, bilinear for texture fractions). Texture rasters are
sand, silt and clay contents (g/kg, as SoilGrids 2.0 publishes them) classified to USCS by
:func:`texture_to_uscs`.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
from scipy import ndimage

from mjtestbed.errors import ConfigError, TerrainError
from mjtestbed.terrain.heightmap import Heightmap
from mjtestbed.terrain.soil.layer import SoilLayer, layer_from_codes
from mjtestbed.terrain.soil.table import SoilTable, TextureRule


def broken_source_rule(file: object, lookup: object, texture: object) -> str | None:
    """The rule a combination of soil sources breaks (a class file and texture rasters at once,
    a lookup without a class file), or None."""
    if file is not None and texture is not None:
        return "give one soil source: file or texture, not both"
    if lookup is not None and file is None:
        return "lookup needs file (the class raster it maps)"
    return None


def grid_transform(hm: Heightmap):
    """The DEM's pixel grid as a rasterio ``Affine`` in its CRS (pixel centres are the posts)."""
    from rasterio.transform import Affine

    if hm.transform is not None:
        return Affine.from_gdal(*hm.transform)
    rows = hm.shape[0]
    dx, dy = hm.cell_size_m
    x0, y0 = hm.origin_m
    return Affine(dx, 0.0, x0 - 0.5 * dx, 0.0, -dy, y0 + (rows - 0.5) * dy)


def _grid_bounds(hm: Heightmap) -> tuple[float, float, float, float]:
    """``(W, S, E, N)`` of the DEM's pixels in its CRS."""
    t = grid_transform(hm)
    rows, cols = hm.shape
    return t.c, t.f + rows * t.e, t.c + cols * t.a, t.f


def _fmt(bounds) -> str:
    return "(" + ", ".join(f"{v:.10g}" for v in bounds) + ")"


def read_aligned(
    path: str | Path,
    hm: Heightmap,
    *,
    categorical: bool,
    dem_name: str = "the DEM",
    source_map=None,
):
    """Band 1 of ``path`` sampled at every DEM post: ``(values, nodata bool)``.

    Texture (``categorical=False``) is bilinear, float64. Classes are nearest neighbour:
    ``source_map(data, mask, used)`` turns the source grid into uint8 codes first (``used``:
    the valid source values the DEM samples), and the codes are sampled.

    Raises:
        TerrainError: unreadable file, a CRS that differs from the DEM's, an extent that does
            not cover the DEM's (the message names both files, CRSs and extents).
    """
    import rasterio
    from rasterio.crs import CRS
    from rasterio.errors import CRSError, RasterioError

    path = Path(path)
    try:
        src = rasterio.open(path)
    except RasterioError as exc:
        raise TerrainError(f"soil raster {path.name}: cannot read it (GDAL: {exc})") from exc
    with src:
        t = src.transform
        if t.b != 0.0 or t.d != 0.0 or t.e >= 0.0:
            raise TerrainError(
                f"soil raster {path.name}: only north-up, unrotated grids are supported"
            )
        try:
            dem_crs = CRS.from_user_input(hm.crs) if hm.crs else None
        except CRSError as exc:
            raise TerrainError(f"{dem_name}: its CRS {hm.crs!r} is not understood ({exc})") from exc
        if (dem_crs is None) != (src.crs is None) or (dem_crs is not None and dem_crs != src.crs):
            raise TerrainError(
                f"soil raster {path.name} has CRS {_crs_name(src.crs)} but {dem_name} has CRS "
                f"{_crs_name(dem_crs)}: reproject the soil raster to the DEM's CRS"
            )
        if hm.transform is None and dem_crs is not None and dem_crs.is_geographic:
            raise TerrainError(
                f"{dem_name} was resampled from geographic coordinates, which drops its "
                "georeferencing: use the soil raster without --resample, or reproject the DEM "
                "and the soil raster to a projected CRS first"
            )
        gt = grid_transform(hm)
        rows, cols = hm.shape
        xs = gt.c + (np.arange(cols) + 0.5) * gt.a
        ys = gt.f + (np.arange(rows) + 0.5) * gt.e
        b = src.bounds
        tol_x, tol_y = 1e-6 * abs(t.a), 1e-6 * abs(t.e)
        if (
            xs[0] < b.left - tol_x
            or xs[-1] > b.right + tol_x
            or ys[-1] < b.bottom - tol_y
            or ys[0] > b.top + tol_y
        ):
            dem_bounds = _grid_bounds(hm)
            raise TerrainError(
                f"soil raster {path.name} extent {_fmt(tuple(b))} does not cover {dem_name} "
                f"extent {_fmt(dem_bounds)} (W, S, E, N in "
                f"{_crs_name(dem_crs) if dem_crs is not None else 'world metres, no CRS'})"
            )
        try:
            band = src.read(1, masked=True)
        except RasterioError as exc:
            raise TerrainError(
                f"soil raster {path.name}: cannot read its pixels (GDAL: {exc})"
            ) from exc
    data = np.ma.getdata(band).astype(np.float64)
    mask = np.ma.getmaskarray(band) | ~np.isfinite(data)
    fc = (xs - t.c) / t.a
    fr = (ys - t.f) / t.e
    ci = np.clip(np.floor(fc).astype(np.intp), 0, data.shape[1] - 1)
    ri = np.clip(np.floor(fr).astype(np.intp), 0, data.shape[0] - 1)
    nodata = mask[np.ix_(ri, ci)]
    if categorical:
        # map the (small) source grid first, then copy one byte per DEM cell
        used = data[np.ix_(np.unique(ri), np.unique(ci))][
            ~mask[np.ix_(np.unique(ri), np.unique(ci))]
        ]
        values = source_map(data, mask, used)[np.ix_(ri, ci)]
    else:
        filled = np.where(mask, 0.0, data)
        rr, cc = np.meshgrid(fr - 0.5, fc - 0.5, indexing="ij")
        values = ndimage.map_coordinates(filled, [rr, cc], order=1, mode="nearest")
    bad = nodata & ~hm.nodata
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise TerrainError(
            f"soil raster {path.name} has nodata under {int(bad.sum())} valid DEM cells "
            f"(first at row {r}, col {c})"
        )
    return values, nodata


def _crs_name(crs) -> str:
    if crs is None:
        return "none"
    epsg = crs.to_epsg()
    return f"EPSG:{epsg}" if epsg else crs.to_wkt()[:60]


def load_lookup(path: str | Path, table: SoilTable) -> dict[int, int]:
    """A class lookup TOML (``[codes]`` ``"<raster value>" = "<USCS type>"``) as code -> code.

    Raises:
        ConfigError: unreadable, not TOML, a non-integer key or an unknown type (named).
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"soil lookup {path}: cannot read it ({exc.strerror})") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"soil lookup {path} is not valid TOML: {exc}") from exc
    codes = data.get("codes")
    if not isinstance(codes, dict) or not codes:
        raise ConfigError(f'soil lookup {path.name}: needs a [codes] table of value = "TYPE"')
    out = {}
    for key, name in codes.items():
        try:
            value = int(key)
        except ValueError:
            raise ConfigError(
                f"soil lookup {path.name}: codes.{key} must be an integer raster value"
            ) from None
        if name not in table.types:
            raise ConfigError(
                f"soil lookup {path.name}: codes.{key}={name!r} is not a soil type "
                f"({', '.join(table.types)})"
            )
        out[value] = table.code_of(name)
    return out


def soil_from_classes(
    path: str | Path,
    hm: Heightmap,
    table: SoilTable,
    climate: str,
    lookup: dict[int, int] | None = None,
    dem_name: str = "the DEM",
) -> SoilLayer:
    """A layer from a soil class raster (``lookup`` maps its values to table codes; without it
    the values are the table's codes)."""
    name = Path(path).name

    def to_codes(data: np.ndarray, mask: np.ndarray, used: np.ndarray) -> np.ndarray:
        if not np.array_equal(used, np.round(used)):
            raise TerrainError(f"soil raster {name}: class values must be integers")
        raw = np.where(mask, 0, data).astype(np.int64)
        if lookup is None:
            if used.size and (used.min() < 0 or used.max() > 255):
                raise TerrainError(f"soil raster {name}: values must be soil table codes 0-255")
            return raw.astype(np.uint8)
        missing = sorted({int(v) for v in np.unique(used)} - set(lookup))
        if missing:
            raise TerrainError(f"soil raster {name}: values {missing[:5]} are not in the lookup")
        keys = np.array(sorted(lookup), np.int64)
        vals = np.array([lookup[k] for k in keys], np.uint8)
        idx = np.clip(np.searchsorted(keys, raw), 0, len(keys) - 1)
        return np.where(~mask & (keys[idx] == raw), vals[idx], np.uint8(0))

    codes, _ = read_aligned(path, hm, categorical=True, dem_name=dem_name, source_map=to_codes)
    return layer_from_codes(hm, codes, table, climate, f"classes:{Path(path).name}")


def texture_to_uscs(
    sand: np.ndarray, silt: np.ndarray, clay: np.ndarray, table: SoilTable
) -> np.ndarray:
    """USCS codes from sand/silt/clay contents (any unit: normalised by their sum).

    The rule (``table.texture``, ASTM D2487 boundaries, Skempton 1953 for plasticity):
    fines = silt + clay; fine-grained when fines >= ``fine_grained_min_fines_pct``: CH when clay
    >= ``fat_clay_min_clay_pct``, CL when clay >= ``lean_clay_min_clay_pct``, else ML;
    coarse-grained: SP when fines < ``clean_sand_max_fines_pct``, else SM. Gravel and rock are
    not identifiable from these three fractions.
    """
    rule: TextureRule = table.texture
    total = sand + silt + clay
    with np.errstate(divide="ignore", invalid="ignore"):
        clay_pct = np.where(total > 0, 100.0 * clay / total, 0.0)
        fines_pct = np.where(total > 0, 100.0 * (silt + clay) / total, 0.0)
    fine = fines_pct >= rule.fine_grained_min_fines_pct
    code = np.where(
        fine,
        np.where(
            clay_pct >= rule.fat_clay_min_clay_pct,
            table.code_of("CH"),
            np.where(
                clay_pct >= rule.lean_clay_min_clay_pct, table.code_of("CL"), table.code_of("ML")
            ),
        ),
        np.where(
            fines_pct < rule.clean_sand_max_fines_pct, table.code_of("SP"), table.code_of("SM")
        ),
    )
    return code.astype(np.uint8)


def soil_from_texture(
    paths: tuple[str | Path, str | Path, str | Path],
    hm: Heightmap,
    table: SoilTable,
    climate: str,
    dem_name: str = "the DEM",
) -> SoilLayer:
    """A layer from sand, silt and clay rasters (g/kg, SoilGrids), in that order."""
    if len(paths) != 3:
        raise ConfigError(f"soil texture needs 3 rasters (sand, silt, clay), got {len(paths)}")
    fractions = []
    for name, p in zip(("sand", "silt", "clay"), paths, strict=True):
        values, _ = read_aligned(p, hm, categorical=False, dem_name=dem_name)
        if (values[~hm.nodata] < 0).any():
            raise TerrainError(f"soil texture {name} raster {Path(p).name}: contents must be >= 0")
        fractions.append(values)
    total = fractions[0] + fractions[1] + fractions[2]
    empty = (total <= 0) & ~hm.nodata
    if empty.any():
        r, c = np.argwhere(empty)[0]
        raise TerrainError(f"soil texture: sand + silt + clay is 0 at DEM cell (row {r}, col {c})")
    codes = texture_to_uscs(*fractions, table)
    names = ",".join(Path(p).name for p in paths)
    return layer_from_codes(hm, codes, table, climate, f"texture:{names}")


def write_soil_outputs(result, out_dir: str | Path) -> list[Path]:
    """Write ``soil_type.tif`` (uint8 codes), ``soil_rci.tif`` (float32 psi),
    ``soil_wetness.tif`` (float32), ``no_go_cause.tif`` (uint8, :data:`CAUSES` codes) and
    ``soil.png`` (type colours, darker where wetter) for a soil-aware analysis, georeferenced
    like the DEM."""
    import rasterio
    from PIL import Image

    soil = result.soil
    layer = soil.layer
    hm = result.heightmap
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rows, cols = hm.shape
    common = {"driver": "GTiff", "width": cols, "height": rows, "count": 1, "compress": "deflate"}
    common |= {"crs": hm.crs, "transform": grid_transform(hm)}
    paths = []
    for name, arr, dtype, nodata in (
        ("soil_type.tif", layer.type_code, "uint8", 0),
        ("soil_rci.tif", layer.rci, "float32", None),
        ("soil_wetness.tif", layer.wetness, "float32", None),
        ("no_go_cause.tif", soil.cause, "uint8", None),
    ):
        path = out_dir / name
        with rasterio.open(path, "w", dtype=dtype, nodata=nodata, **common) as dst:
            dst.write(arr.astype(dtype), 1)
        paths.append(path)
    lut = np.zeros((256, 3), np.float32)
    for t in layer.table.types.values():
        lut[t.code] = t.colour
    shade = 1.0 - 0.5 * layer.wetness[..., None]
    rgb = np.clip(lut[layer.type_code] * shade, 0, 255).astype(np.uint8)
    png = out_dir / "soil.png"
    Image.fromarray(rgb, mode="RGB").save(png)
    legend = {name: list(t.colour) for name, t in layer.table.types.items()}
    png_legend = out_dir / "soil.png.json"
    png_legend.write_text(
        json.dumps({"legend_rgb": legend, "shade": "x (1 - 0.5 w)"}) + "\n", "utf-8"
    )
    return [*paths, png, png_legend]


__all__ = [
    "grid_transform",
    "load_lookup",
    "read_aligned",
    "soil_from_classes",
    "soil_from_texture",
    "texture_to_uscs",
    "write_soil_outputs",
]
