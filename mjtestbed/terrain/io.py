"""Heightmap I/O: grayscale PNG (8/16-bit + JSON sidecar), ``.npy``, GeoTIFF, DTED, SRTM ``.hgt``.

Conventions:

* A sidecar is ``<file>.json`` beside the raster (``map.png`` -> ``map.png.json``). It records
  the elevation range of a PNG, the cell sizes, the origin and the CRS, so a read round-trips.
* DEMs go through rasterio (GDAL). Pixel values are samples at pixel centres: sample
  ``(r, c)`` sits at the centre of pixel ``(r, c)``.
* Projected (or CRS-less) rasters keep their coordinates: ``origin_m`` is the source position of
  the south-west pixel centre and ``dx, dy`` the pixel size. Geographic rasters (degrees) get a
  local tangent plane: ``origin_m = (0, 0)`` at the south-west sample, ``dy = Δφ·R`` and one
  ``dx = Δλ·R·cos φ`` per row (φ the row's latitude), R = ``EARTH_RADIUS_M``.
* Nodata (the raster's nodata value, SRTM voids −32768, DTED −32767, NaN) stays nodata.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from mjtestbed.errors import TerrainError
from mjtestbed.terrain.heightmap import EARTH_RADIUS_M, Heightmap

SIDECAR_FORMAT = "mjtestbed-heightmap"
SIDECAR_VERSION = 1
PNG_SUFFIXES = (".png",)
NPY_SUFFIXES = (".npy",)
GEOTIFF_SUFFIXES = (".tif", ".tiff")
DEM_SUFFIXES = (".dt0", ".dt1", ".dt2", ".hgt")

Window = tuple[int, int, int, int]
"""A pixel window ``(row0, col0, rows, cols)``."""
BBox = tuple[float, float, float, float]
"""A bounding box ``(west, south, east, north)`` in the source CRS units."""


def sidecar_path(path: str | Path) -> Path:
    """The JSON sidecar of a raster: ``<file>.json``."""
    path = Path(path)
    return path.with_name(path.name + ".json")


def parse_bbox(text: str) -> BBox:
    """Parse ``"W,S,E,N"`` into a bbox tuple.

    Raises:
        TerrainError: not four numbers, or W >= E or S >= N.
    """
    try:
        w, s, e, n = (float(v) for v in text.split(","))
    except ValueError as exc:
        raise TerrainError(f"bbox={text!r} must be four numbers W,S,E,N") from exc
    return _check_bbox((w, s, e, n))


def _check_bbox(bbox: BBox) -> BBox:
    w, s, e, n = (float(v) for v in bbox)
    if not all(math.isfinite(v) for v in (w, s, e, n)):
        raise TerrainError(f"bbox={(w, s, e, n)} must be finite")
    if not (w < e and s < n):
        raise TerrainError(f"bbox={(w, s, e, n)} needs W < E and S < N")
    return w, s, e, n


# --------------------------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------------------------
def read_heightmap(
    path: str | Path,
    *,
    z_range: tuple[float, float] | None = None,
    bbox: BBox | None = None,
    window: Window | None = None,
    cell_size_m: float | tuple[float, float] | None = None,
    resample_m: float | None = None,
) -> Heightmap:
    """Read a heightmap from PNG, ``.npy``, GeoTIFF, DTED or SRTM ``.hgt``.

    Args:
        path: the file; the format follows the suffix (other suffixes are tried with rasterio).
        z_range: ``(z_min, z_max)`` metres for a PNG: intensity 0 (or 1 when the sidecar
            reserves 0 for nodata) maps to z_min and full scale to z_max. Overrides the sidecar.
        bbox: ``(W, S, E, N)`` crop in the source CRS (metres for PNG/npy and projected
            rasters, degrees for geographic ones); the samples whose centres lie inside are kept.
        window: ``(row0, col0, rows, cols)`` pixel crop, applied after ``bbox``.
        cell_size_m: spacing of a PNG or ``.npy`` without a sidecar (default 1 m).
        resample_m: resample to this uniform cell size after cropping (for physics).

    Raises:
        TerrainError: missing file or a directory, unreadable or unknown format (the message
            names the file and the format it was read as), missing z range, empty crop.
    """
    path = Path(path)
    if path.is_dir():
        raise TerrainError(f"heightmap file {str(path)!r} is a directory, not a file")
    if not path.is_file():
        raise TerrainError(f"heightmap file {str(path)!r} does not exist")
    if cell_size_m is not None:
        cells = (cell_size_m,) if np.isscalar(cell_size_m) else tuple(cell_size_m)
        if not all(math.isfinite(float(v)) and float(v) > 0 for v in cells):
            raise TerrainError(f"cell_size_m={cell_size_m!r} must be finite and > 0 m")
    if bbox is not None:
        bbox = _check_bbox(bbox)
    suffix = path.suffix.lower()
    if suffix in PNG_SUFFIXES:
        hm = crop_heightmap(_read_png(path, z_range, cell_size_m), bbox)
    elif suffix in NPY_SUFFIXES:
        hm = crop_heightmap(_read_npy(path, cell_size_m), bbox)
    else:
        hm = _read_raster(path, bbox)
    if window is not None:
        hm = hm.window(*(int(v) for v in window))
    if resample_m is not None:
        hm = hm.resample(float(resample_m))
    return hm


def _read_sidecar(path: Path) -> dict | None:
    side = sidecar_path(path)
    if not side.is_file():
        return None
    try:
        meta = json.loads(side.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise TerrainError(f"sidecar {side} is not valid JSON: {exc}") from exc
    if not isinstance(meta, dict) or meta.get("format") != SIDECAR_FORMAT:
        fmt = meta.get("format") if isinstance(meta, dict) else type(meta).__name__
        raise TerrainError(f"sidecar {side} has format={fmt!r}, not {SIDECAR_FORMAT}")
    cell = meta.get("cell_size_m")
    if not (
        isinstance(cell, list)
        and len(cell) == 2
        and all(isinstance(v, int | float) and not isinstance(v, bool) for v in cell)
    ):
        raise TerrainError(f"sidecar {side}: cell_size_m={cell!r} must be [dx, dy] in metres")
    return meta


def _spacing(meta: dict | None, cell_size_m, rows: int) -> tuple[np.ndarray, float]:
    if cell_size_m is not None:
        dx, dy = (cell_size_m, cell_size_m) if np.isscalar(cell_size_m) else cell_size_m
        return np.full(rows, float(dx)), float(dy)
    if meta is None:
        return np.full(rows, 1.0), 1.0
    dx = np.asarray(meta.get("dx_m", meta["cell_size_m"][0]), np.float64)
    return np.broadcast_to(dx, (rows,)).copy(), float(meta["cell_size_m"][1])


def _from_meta(elev, nodata, meta, cell_size_m) -> Heightmap:
    dx, dy = _spacing(meta, cell_size_m, elev.shape[0])
    origin = tuple(meta.get("origin_m", (0.0, 0.0))) if meta else (0.0, 0.0)
    crs = meta.get("crs") if meta else None
    transform = tuple(meta["transform"]) if meta and meta.get("transform") else None
    return Heightmap(elev, dx, dy, origin, nodata, crs, transform)


def _read_png(path: Path, z_range, cell_size_m) -> Heightmap:
    from PIL import Image

    try:
        with Image.open(path) as img:
            mode = img.mode
            if mode not in ("L", "I;16", "I;16B", "I", "LA"):
                raise TerrainError(
                    f"PNG {path.name} has mode {mode}; a grayscale image is required"
                )
            arr = np.asarray(img.getchannel(0) if mode == "LA" else img)
    except (OSError, ValueError, SyntaxError, Image.DecompressionBombError) as exc:
        # UnidentifiedImageError (not an image), truncated data, a corrupt chunk
        raise TerrainError(f"{path.name} is not a readable PNG image: {exc}") from exc
    meta = _read_sidecar(path)
    bits = 8 if arr.dtype == np.uint8 else 16
    full = float(2**bits - 1)
    if z_range is None:
        if meta is None or "z_range_m" not in meta:
            raise TerrainError(
                f"PNG {path.name} has no sidecar {sidecar_path(path).name}: give z_range "
                "(z_min, z_max) in metres (--z-range on the CLI)"
            )
        z_range = tuple(meta["z_range_m"])
    z_min, z_max = (float(v) for v in z_range)
    if not (math.isfinite(z_min) and math.isfinite(z_max) and z_max > z_min):
        raise TerrainError(f"z_range={(z_min, z_max)} must be finite with z_max > z_min")
    if meta is not None and meta.get("bit_depth", bits) != bits:
        raise TerrainError(
            f"PNG {path.name} is {bits}-bit but its sidecar says {meta['bit_depth']}"
        )
    nodata_i = meta.get("nodata_intensity") if meta else None
    lo = 1.0 if nodata_i == 0 else 0.0
    intensity = arr.astype(np.float64)
    elev = z_min + (intensity - lo) * ((z_max - z_min) / (full - lo))
    nodata = arr == nodata_i if nodata_i is not None else None
    return _from_meta(elev.astype(np.float32), nodata, meta, cell_size_m)


def _read_npy(path: Path, cell_size_m) -> Heightmap:
    with path.open("rb") as f:
        magic = f.read(6)
    if magic != b"\x93NUMPY":
        raise TerrainError(f"{path.name} is not a NumPy .npy file (no .npy header)")
    try:
        arr = np.load(path, allow_pickle=False)
    except ValueError as exc:
        if "pickle" in str(exc).lower():
            raise TerrainError(
                f"{path.name} holds Python objects; a plain 2-D numeric array is required"
            ) from exc
        raise TerrainError(f"{path.name} is not a readable .npy array: {exc}") from exc
    except (OSError, EOFError) as exc:
        raise TerrainError(f"{path.name} is not a readable .npy array: {exc}") from exc
    if arr.ndim != 2 or not np.issubdtype(arr.dtype, np.number):
        raise TerrainError(
            f"{path.name} must hold a 2-D numeric array, got {arr.dtype} {arr.shape}"
        )
    arr = arr.astype(np.float32)
    nodata = ~np.isfinite(arr)
    return _from_meta(arr, nodata if nodata.any() else None, _read_sidecar(path), cell_size_m)


def crop_heightmap(hm: Heightmap, bbox: BBox | None) -> Heightmap:
    """Crop a metric heightmap to the posts inside a world-metres bbox."""
    if bbox is None:
        return hm
    w, s, e, n = bbox
    x0, y0 = hm.origin_m
    dx, dy = hm.cell_size_m
    rows, cols = hm.shape
    c0 = max(0, math.ceil((w - x0) / dx - 1e-9))
    c1 = min(cols - 1, math.floor((e - x0) / dx + 1e-9))
    r0 = max(0, (rows - 1) - math.floor((n - y0) / dy + 1e-9))
    r1 = min(rows - 1, (rows - 1) - math.ceil((s - y0) / dy - 1e-9))
    return _window_or_error(hm, r0, c0, r1, c1, bbox)


def _window_or_error(hm: Heightmap, r0: int, c0: int, r1: int, c1: int, bbox: BBox) -> Heightmap:
    if r1 - r0 < 1 or c1 - c0 < 1:
        raise TerrainError(
            f"bbox={bbox!r} keeps fewer than 2 x 2 samples of the map "
            f"(extent {hm.extent_m if hm.transform is None else 'in source CRS'})"
        )
    return hm.window(r0, c0, r1 - r0 + 1, c1 - c0 + 1)


def _gdal_cause(exc: BaseException) -> str:
    """The GDAL message behind a rasterio error (rasterio's own says "See previous exception")."""
    inner = exc.__cause__ or exc.__context__
    return str(inner if inner is not None else exc)


@contextlib.contextmanager
def _gdal_io_errors() -> Iterator[list[str]]:
    """Collect GDAL's "IO error" messages (logged by rasterio, not raised) inside the block.

    A file cut short in its header opens with the tags it could not read dropped; these
    messages are then the only sign of it.
    """
    found: list[str] = []

    def catch(record: logging.LogRecord) -> bool:  # taken into the one error line, not logged
        text = record.getMessage()
        if "IO error" in text or "Read error" in text:
            found.append(text)
            return False
        return True

    log = logging.getLogger("rasterio._env")
    log.addFilter(catch)
    try:
        yield found
    finally:
        log.removeFilter(catch)


def _read_raster(path: Path, bbox: BBox | None) -> Heightmap:
    import rasterio
    from rasterio.errors import NotGeoreferencedWarning, RasterioError
    from rasterio.transform import Affine
    from rasterio.windows import Window as RWindow

    kind = "a GeoTIFF" if path.suffix.lower() in GEOTIFF_SUFFIXES else "a DEM raster"
    damaged = f"the file is damaged or cut short ({path.stat().st_size} bytes)"
    try:
        with _gdal_io_errors() as io_errors, warnings.catch_warnings():
            warnings.simplefilter("ignore", NotGeoreferencedWarning)  # a symptom: see io_errors
            src = rasterio.open(path)
    except RasterioError as exc:
        raise TerrainError(f"cannot read {path.name} as {kind} (GDAL: {_gdal_cause(exc)})") from exc
    if io_errors:
        src.close()
        raise TerrainError(f"{path.name}: {damaged} (GDAL: {io_errors[0]})")
    with src:
        t = src.transform
        if t.b != 0.0 or t.d != 0.0:
            raise TerrainError(f"{path.name} has a rotated geotransform {t}; not supported")
        if t.e >= 0.0:
            raise TerrainError(f"{path.name} is stored south-up (pixel height {t.e} >= 0)")
        rwin = None
        if bbox is not None:
            w, s, e, n = bbox
            # Pixels whose centres lie inside the bbox.
            c0 = max(0, math.ceil((w - t.c) / t.a - 0.5 - 1e-9))
            c1 = min(src.width - 1, math.floor((e - t.c) / t.a - 0.5 + 1e-9))
            r0 = max(0, math.ceil((t.f - n) / -t.e - 0.5 - 1e-9))
            r1 = min(src.height - 1, math.floor((t.f - s) / -t.e - 0.5 + 1e-9))
            if r1 - r0 < 1 or c1 - c0 < 1:
                raise TerrainError(
                    f"bbox={bbox!r} keeps fewer than 2 x 2 pixels of {path.name} "
                    f"(bounds {tuple(src.bounds)})"
                )
            rwin = RWindow(c0, r0, c1 - c0 + 1, r1 - r0 + 1)
            # (src.window_transform uses affine's deprecated `*`; shift the origin directly)
            t = Affine(t.a, 0.0, t.c + c0 * t.a, 0.0, t.e, t.f + r0 * t.e)
        try:
            band = src.read(1, window=rwin, masked=True)
        except RasterioError as exc:  # a truncated or corrupt file opens but fails here
            raise TerrainError(
                f"{path.name}: cannot read its pixels: {damaged} (GDAL: {_gdal_cause(exc)})"
            ) from exc
        crs = src.crs
    data = np.ma.getdata(band).astype(np.float64)
    nodata = np.ma.getmaskarray(band) | ~np.isfinite(data)
    rows = data.shape[0]
    if crs is not None and crs.is_geographic:
        lat = t.f + (np.arange(rows) + 0.5) * t.e
        if np.any(np.abs(lat) >= 90.0):
            raise TerrainError(f"{path.name}: row latitudes reach the pole; cannot make metres")
        dy = math.radians(-t.e) * EARTH_RADIUS_M
        dx = math.radians(t.a) * EARTH_RADIUS_M * np.cos(np.radians(lat))
        origin = (0.0, 0.0)
    else:
        dx = np.full(rows, float(t.a))
        dy = float(-t.e)
        origin = (t.c + 0.5 * t.a, t.f + (rows - 0.5) * t.e)
    crs_text = None
    if crs is not None:
        epsg = crs.to_epsg()
        crs_text = f"EPSG:{epsg}" if epsg else crs.to_wkt()
    return Heightmap(data.astype(np.float32), dx, dy, origin, nodata, crs_text, tuple(t.to_gdal()))


# --------------------------------------------------------------------------------------------
# writing
# --------------------------------------------------------------------------------------------
def _meta(hm: Heightmap, **extra) -> dict:
    dx, dy = hm.cell_size_m
    meta = {
        "format": SIDECAR_FORMAT,
        "version": SIDECAR_VERSION,
        "shape": list(hm.shape),
        "cell_size_m": [dx, dy],
        "origin_m": list(hm.origin_m),
        "crs": hm.crs,
        "transform": list(hm.transform) if hm.transform is not None else None,
    }
    if not np.allclose(hm.dx_m, hm.dx_m[0], rtol=0, atol=0):
        meta["dx_m"] = [float(v) for v in hm.dx_m]
    meta.update(extra)
    return meta


def write_heightmap(
    hm: Heightmap,
    path: str | Path,
    *,
    bit_depth: int = 16,
    z_range: tuple[float, float] | None = None,
    sidecar: bool = True,
) -> Path:
    """Write a heightmap; the format follows the suffix.

    * ``.png``: grayscale ``bit_depth`` 8 or 16; intensity is linear in elevation over
      ``z_range`` (default: the valid range). With nodata, intensity 0 is reserved for nodata
      and valid cells use ``1 .. 2**bits - 1``. A sidecar is always written (it carries the z
      range).
    * ``.npy``: float32 elevation with NaN at nodata; a sidecar unless ``sidecar=False``.
    * ``.tif``/``.tiff``: float32 GeoTIFF, nodata NaN, with the source CRS and transform when
      known, else a CRS-less transform from the origin and cell size (metres). No sidecar:
      the GeoTIFF's own CRS and transform round-trip.

    Returns:
        The path written.

    Raises:
        TerrainError: unknown suffix, bad bit depth, or elevation outside ``z_range``.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    path.parent.mkdir(parents=True, exist_ok=True)
    if suffix in PNG_SUFFIXES:
        _write_png(hm, path, bit_depth, z_range)
    elif suffix in NPY_SUFFIXES:
        elev = hm.elevation_m.copy()
        elev[hm.nodata] = np.nan
        np.save(path, elev)
        if sidecar:
            sidecar_path(path).write_text(json.dumps(_meta(hm), indent=2) + "\n", encoding="utf-8")
    elif suffix in GEOTIFF_SUFFIXES:
        _write_geotiff(hm, path)
    else:
        raise TerrainError(
            f"cannot write {path.name}: suffix {suffix!r} is not one of "
            f"{', '.join(PNG_SUFFIXES + NPY_SUFFIXES + GEOTIFF_SUFFIXES)}"
        )
    return path


def _write_png(hm: Heightmap, path: Path, bit_depth: int, z_range) -> None:
    from PIL import Image

    if bit_depth not in (8, 16):
        raise TerrainError(f"bit_depth={bit_depth} must be 8 or 16")
    z_min, z_max = hm.valid_range_m if z_range is None else (float(v) for v in z_range)
    if z_max <= z_min:  # a flat map: any non-empty range represents it
        z_max = z_min + 1.0
    valid = hm.elevation_m[~hm.nodata]
    if valid.min() < z_min or valid.max() > z_max:
        raise TerrainError(
            f"elevation range [{valid.min():.3f}, {valid.max():.3f}] m lies outside "
            f"z_range=({z_min}, {z_max})"
        )
    full = 2**bit_depth - 1
    has_nodata = bool(hm.nodata.any())
    lo = 1 if has_nodata else 0
    scaled = (hm.elevation_m.astype(np.float64) - z_min) * ((full - lo) / (z_max - z_min)) + lo
    dtype = np.uint8 if bit_depth == 8 else np.uint16
    arr = np.clip(np.rint(scaled), lo, full).astype(dtype)
    if has_nodata:
        arr[hm.nodata] = 0
    Image.fromarray(arr).save(path)
    meta = _meta(
        hm,
        bit_depth=bit_depth,
        z_range_m=[z_min, z_max],
        nodata_intensity=0 if has_nodata else None,
    )
    sidecar_path(path).write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")


def _write_geotiff(hm: Heightmap, path: Path) -> None:
    import rasterio
    from rasterio.transform import Affine

    rows, cols = hm.shape
    if hm.transform is not None:
        transform = Affine.from_gdal(*hm.transform)
    else:
        dx, dy = hm.cell_size_m
        x0, y0 = hm.origin_m
        north = y0 + (rows - 1) * dy
        transform = Affine(dx, 0.0, x0 - 0.5 * dx, 0.0, -dy, north + 0.5 * dy)
    elev = hm.elevation_m.copy()
    elev[hm.nodata] = np.nan
    with rasterio.open(
        path,
        "w",
        driver="GTiff",
        width=cols,
        height=rows,
        count=1,
        dtype="float32",
        crs=hm.crs,
        transform=transform,
        nodata=float("nan"),
        compress="deflate",
    ) as dst:
        dst.write(elev, 1)
