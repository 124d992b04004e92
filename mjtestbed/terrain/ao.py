"""An area of operations (AO) cut from a DEM: bbox in lon/lat or the file's CRS, window, resample.

The AO is read through rasterio's windowed read (only the pixels of the AO leave the disk, never
the whole tile), keeps its CRS and a geotransform of the grid it ends up on (so
:func:`mjtestbed.terrain.geo.georeference_for` places it on the Earth after a resample too), and
keeps voids as nodata (NO_GO in the analysis). Before anything is read, the size of the grid the
request makes is estimated and a request that would not fit in ``max_memory_mb`` is refused with
what it needs.

Order of operations: ``bbox`` (in ``bbox_crs``) selects the pixels whose centres lie inside it;
``window`` ``(row0, col0, rows, cols)`` is then a pixel window *inside* that crop (or inside the
whole file without a bbox); ``resample_m`` resamples the result to a uniform metric cell.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np

from mjtestbed.errors import TerrainError
from mjtestbed.terrain.heightmap import EARTH_RADIUS_M, Heightmap
from mjtestbed.terrain.io import (
    NPY_SUFFIXES,
    PNG_SUFFIXES,
    BBox,
    Window,
    read_heightmap,
)

BBoxCrs = Literal["lonlat", "file"]
"""``lonlat``: a bbox in WGS-84 degrees (W, S, E, N); ``file``: in the file's own CRS units."""

BYTES_PER_CELL = 64
"""Peak bytes per grid cell of a map and its analysis (elevation, nodata, resample coordinates,
slope, classes, clearance and component labels), measured on the 10 km SRTM benchmark."""

DEFAULT_MAX_MEMORY_MB = 4096.0
"""Default ceiling on the estimated memory of an AO grid, MB."""


@dataclass(frozen=True)
class AreaInfo:
    """What an AO request selects, known before its pixels are read.

    Attributes:
        path: the DEM file.
        crs: the file's CRS text (``EPSG:n`` or WKT), or None.
        bbox_file: the requested bbox in the file's CRS, or None for the whole file.
        pixel_window: ``(row0, col0, rows, cols)`` of the file's pixels that will be read.
        cell_size_m: ``(dx, dy)`` of the source pixels in metres (at the AO's centre).
        size_m: ``(width, height)`` of the AO in metres.
        grid_shape: ``(rows, cols)`` of the grid after ``resample_m``.
    """

    path: Path
    crs: str | None
    bbox_file: BBox | None
    pixel_window: Window
    cell_size_m: tuple[float, float]
    size_m: tuple[float, float]
    grid_shape: tuple[int, int]

    @property
    def estimated_mb(self) -> float:
        """Estimated peak memory of the grid and its analysis, MB."""
        rows, cols = self.grid_shape
        src_rows, src_cols = self.pixel_window[2:]
        return (rows * cols + src_rows * src_cols) * BYTES_PER_CELL / 1e6


def _crs_text(crs) -> str | None:
    if crs is None:
        return None
    epsg = crs.to_epsg()
    return f"EPSG:{epsg}" if epsg else crs.to_wkt()


def _fmt_bbox(b) -> str:
    return "(" + ", ".join(f"{v:.9g}" for v in b) + ")"


def bbox_in_file_crs(
    bbox: BBox, bbox_crs: BBoxCrs, crs: Any, name: str, field: str = "terrain.bbox_crs"
) -> BBox:
    """``bbox`` in the file's CRS: a lon/lat one transformed (densified edges), else as given.

    Args:
        bbox: ``(W, S, E, N)`` in ``bbox_crs``.
        bbox_crs: ``lonlat`` (WGS-84 degrees) or ``file``.
        crs: the file's CRS (a rasterio ``CRS``), or None when it has none.
        name: the file's name, for the message.
        field: the setting that chose ``bbox_crs``, for the message.

    Raises:
        TerrainError: a lon/lat bbox on a file without a CRS.
    """
    from rasterio.warp import transform_bounds

    if bbox_crs != "lonlat":
        return tuple(float(v) for v in bbox)  # type: ignore[return-value]
    if crs is None:
        raise TerrainError(
            f"{field}='lonlat': {name} has no CRS, so a lon/lat bbox cannot be placed on it; "
            f"give the bbox in its own coordinates with {field}='file'"
        )
    return tuple(transform_bounds("EPSG:4326", crs, *bbox, densify_pts=21))  # type: ignore[return-value]


def inspect_area(
    path: str | Path,
    *,
    bbox: BBox | None = None,
    bbox_crs: BBoxCrs = "lonlat",
    window: Window | None = None,
    resample_m: float | None = None,
) -> AreaInfo:
    """Resolve an AO request on a DEM from its metadata alone (no pixels are read).

    Raises:
        TerrainError: the file is not a georeferenced raster, the bbox lies (partly) outside
            it, a lon/lat bbox on a file without a CRS, or the window leaves the crop.
    """
    import rasterio
    from rasterio.errors import RasterioError

    path = Path(path)
    if not path.is_file():
        raise TerrainError(f"terrain.file {str(path)!r} does not exist")
    try:
        src = rasterio.open(path)
    except RasterioError as exc:
        raise TerrainError(f"terrain.file: cannot read {path.name} as a DEM (GDAL: {exc})") from exc
    with src:
        t, crs, width, height = src.transform, src.crs, src.width, src.height
        bounds = tuple(src.bounds)
    if t.e >= 0.0 or t.b != 0.0 or t.d != 0.0:
        raise TerrainError(f"terrain.file {path.name}: a north-up, unrotated raster is required")
    bbox_file = None
    r0, c0, r1, c1 = 0, 0, height - 1, width - 1
    if bbox is not None:
        bbox_file = bbox_in_file_crs(bbox, bbox_crs, crs, path.name)
        w, s, e, n = bbox_file
        tol_x, tol_y = 0.5 * t.a, 0.5 * -t.e  # half a pixel: a bbox drawn on the tile's edge
        if (
            w < bounds[0] - tol_x
            or s < bounds[1] - tol_y
            or e > bounds[2] + tol_x
            or n > bounds[3] + tol_y
        ):
            where = (
                "lies outside"
                if (e < bounds[0] or w > bounds[2] or n < bounds[1] or s > bounds[3])
                else "extends beyond"
            )
            shown = (
                f"{_fmt_bbox(bbox)} lon/lat = {_fmt_bbox(bbox_file)} in the file's CRS"
                if (bbox_crs == "lonlat")
                else _fmt_bbox(bbox_file)
            )
            raise TerrainError(
                f"terrain.bbox {shown} {where} {path.name}, whose bounds are "
                f"{_fmt_bbox(bounds)} (W, S, E, N in {_crs_text(crs) or 'pixel units'})"
            )
        c0 = max(0, math.ceil((w - t.c) / t.a - 0.5 - 1e-9))
        c1 = min(width - 1, math.floor((e - t.c) / t.a - 0.5 + 1e-9))
        r0 = max(0, math.ceil((t.f - n) / -t.e - 0.5 - 1e-9))
        r1 = min(height - 1, math.floor((t.f - s) / -t.e - 0.5 + 1e-9))
        if r1 - r0 < 1 or c1 - c0 < 1:
            raise TerrainError(
                f"terrain.bbox {_fmt_bbox(bbox)} keeps fewer than 2 x 2 pixels of {path.name} "
                f"(pixel size {t.a:g} x {-t.e:g} in its CRS)"
            )
    if window is not None:
        wr0, wc0, wrows, wcols = (int(v) for v in window)
        n_r, n_c = r1 - r0 + 1, c1 - c0 + 1
        if wrows < 2 or wcols < 2 or wr0 < 0 or wc0 < 0 or wr0 + wrows > n_r or wc0 + wcols > n_c:
            raise TerrainError(
                f"terrain.window {tuple(window)} (row0, col0, rows, cols) must lie inside the "
                f"{n_r} x {n_c} pixels {'of the bbox' if bbox is not None else 'of ' + path.name}"
                " and be at least 2 x 2"
            )
        r0, c0 = r0 + wr0, c0 + wc0
        r1, c1 = r0 + wrows - 1, c0 + wcols - 1
    rows, cols = r1 - r0 + 1, c1 - c0 + 1
    if crs is not None and crs.is_geographic:
        lat_mid = t.f + (0.5 * (r0 + r1) + 0.5) * t.e
        dx = math.radians(t.a) * EARTH_RADIUS_M * math.cos(math.radians(lat_mid))
        dy = math.radians(-t.e) * EARTH_RADIUS_M
    else:
        dx, dy = float(t.a), float(-t.e)
    size = ((cols - 1) * dx, (rows - 1) * dy)
    grid = (rows, cols)
    if resample_m is not None:
        if not (math.isfinite(resample_m) and resample_m > 0):
            raise TerrainError(f"terrain.resample_m={resample_m!r} must be finite and > 0 m")
        grid = (max(2, round(size[1] / resample_m) + 1), max(2, round(size[0] / resample_m) + 1))
    return AreaInfo(path, _crs_text(crs), bbox_file, (r0, c0, rows, cols), (dx, dy), size, grid)


def read_area(
    path: str | Path,
    *,
    bbox: BBox | None = None,
    bbox_crs: BBoxCrs = "lonlat",
    window: Window | None = None,
    resample_m: float | None = None,
    max_memory_mb: float = DEFAULT_MAX_MEMORY_MB,
) -> Heightmap:
    """Read an AO from a DEM (GeoTIFF, DTED, SRTM ``.hgt``) or a PNG / ``.npy`` heightmap.

    DEMs are read windowed (only the AO's pixels) after :func:`inspect_area` has checked the
    request and its memory estimate. PNG and ``.npy`` maps take ``bbox`` in world metres
    (``bbox_crs='file'``) and are small by nature, so they are read whole.

    Args:
        path: the file.
        bbox: ``(W, S, E, N)``, in WGS-84 degrees (``bbox_crs='lonlat'``) or the file's CRS.
        bbox_crs: the CRS of ``bbox``.
        window: ``(row0, col0, rows, cols)`` pixels inside the bbox crop (or the file).
        resample_m: resample the AO to this uniform cell size, m.
        max_memory_mb: refuse a request whose estimated grid memory exceeds this, MB.

    Raises:
        TerrainError: every rule of :func:`inspect_area`, or an estimate over ``max_memory_mb``
            (the message says how much is needed and the coarsest ``resample_m`` that fits).
    """
    path = Path(path)
    if path.suffix.lower() in PNG_SUFFIXES + NPY_SUFFIXES:
        if bbox is not None and bbox_crs == "lonlat":
            raise TerrainError(
                f"terrain.bbox_crs='lonlat': {path.name} is not georeferenced (PNG/.npy); give "
                "terrain.bbox in the map's world metres with terrain.bbox_crs='file'"
            )
        return read_heightmap(path, bbox=bbox, window=window, resample_m=resample_m)
    info = inspect_area(path, bbox=bbox, bbox_crs=bbox_crs, window=window, resample_m=resample_m)
    need = info.estimated_mb
    if need > max_memory_mb:
        w_m, h_m = info.size_m
        cells_ok = (
            max_memory_mb * 1e6 / BYTES_PER_CELL - info.pixel_window[2] * info.pixel_window[3]
        )
        hint = (
            f"a terrain.resample_m of at least {math.sqrt(w_m * h_m / cells_ok):.3g} m fits"
            if cells_ok > 0
            else "even the source grid does not fit: a smaller terrain.bbox is needed"
        )
        rows, cols = info.grid_shape
        raise TerrainError(
            f"terrain: the AO of {w_m / 1000:.3g} x {h_m / 1000:.3g} km at "
            f"{'resample_m=' + format(resample_m, 'g') + ' m' if resample_m else 'source cells'}"
            f" makes a {rows:,} x {cols:,} grid, about {need:,.0f} MB for the map and its "
            f"analysis ({BYTES_PER_CELL} B a cell), over terrain.max_memory_mb="
            f"{max_memory_mb:g}; {hint}, or use a smaller terrain.bbox"
        )
    rows, cols = info.pixel_window[2:]
    hm = read_heightmap(path, bbox=_pixel_bbox(path, info.pixel_window))
    if hm.shape != (rows, cols):  # the centre rule of io.read_heightmap must agree with ours
        raise TerrainError(f"{path.name}: read {hm.shape} pixels for window {info.pixel_window}")
    if resample_m is None:
        return hm
    return _resampled_keeping_transform(hm, float(resample_m))


def _pixel_bbox(path: Path, pixel_window: Window) -> BBox:
    """A bbox in the file's CRS whose pixel-centre crop is exactly ``pixel_window``."""
    import rasterio

    with rasterio.open(path) as src:
        t = src.transform
    r0, c0, rows, cols = pixel_window
    # edges a quarter pixel outside the first/last kept centres: no float rounding can flip them
    w = t.c + (c0 + 0.25) * t.a
    e = t.c + (c0 + cols - 0.25) * t.a
    n = t.f + (r0 + 0.25) * t.e
    s = t.f + (r0 + rows - 0.25) * t.e
    return w, s, e, n


def _resampled_keeping_transform(hm: Heightmap, cell_m: float) -> Heightmap:
    """``hm.resample(cell_m)`` with a source-CRS geotransform of the new posts.

    The resample keeps the extent, so the new posts are evenly spaced in the source CRS too:
    pixel size scales by ``(n_old - 1) / (n_new - 1)`` on each axis.
    """
    out = hm.resample(cell_m)
    if hm.transform is None:
        return out
    x0, px_w, _, y0, _, px_h = hm.transform
    rows, cols = hm.shape
    n_rows, n_cols = out.shape
    new_w = px_w * (cols - 1) / (n_cols - 1)
    new_h = px_h * (rows - 1) / (n_rows - 1)
    first_x = x0 + 0.5 * px_w  # centre of the first post, unchanged by the resample
    first_y = y0 + 0.5 * px_h
    transform = (first_x - 0.5 * new_w, new_w, 0.0, first_y - 0.5 * new_h, 0.0, new_h)
    return replace(out, transform=transform)


def area_manifest(
    path: str | Path,
    *,
    bbox: BBox | None = None,
    bbox_crs: BBoxCrs = "lonlat",
    window: Window | None = None,
    resample_m: float | None = None,
) -> dict:
    """What results record of an AO: its name, file, bbox (as given and in the file's CRS), CRS,
    pixel window, size and grid; from the file's metadata only (no pixels are read)."""
    path = Path(path)
    if path.suffix.lower() in PNG_SUFFIXES + NPY_SUFFIXES:
        return {"name": path.stem, "file": str(path), "bbox": bbox, "bbox_crs": bbox_crs}
    info = inspect_area(path, bbox=bbox, bbox_crs=bbox_crs, window=window, resample_m=resample_m)
    return {
        "name": path.stem,
        "file": str(path),
        "bbox": list(bbox) if bbox is not None else None,
        "bbox_crs": bbox_crs,
        "crs": info.crs,
        "bbox_file_crs": list(info.bbox_file) if info.bbox_file is not None else None,
        "pixel_window": list(info.pixel_window),
        "size_km": [round(v / 1000.0, 4) for v in info.size_m],
        "grid": list(info.grid_shape),
    }


def largest_component_span_m(labels: np.ndarray, cell_size_m: tuple[float, float]) -> float:
    """Diagonal of the bounding box of the largest labelled component, m (0 when none)."""
    from scipy import ndimage

    if labels.max() == 0:
        return 0.0
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    biggest = int(sizes.argmax())
    sl = ndimage.find_objects((labels == biggest).astype(np.int32))[0]
    rows = sl[0].stop - sl[0].start - 1
    cols = sl[1].stop - sl[1].start - 1
    return math.hypot(cols * cell_size_m[0], rows * cell_size_m[1])
