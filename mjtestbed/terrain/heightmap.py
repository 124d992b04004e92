"""The Heightmap: elevation in metres on a regular grid, with cell sizes, origin, nodata and CRS."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from mjtestbed.errors import TerrainError

EARTH_RADIUS_M = 6_371_008.8
"""Mean Earth radius (IUGG) used for the metric spacing of geographic grids."""


@dataclass(frozen=True, eq=False)
class Heightmap:
    """Elevation samples on a regular grid.

    Samples are grid posts: sample ``(r, c)`` sits at world
    ``x = origin_m[0] + c * mean(dx)`` and ``y = origin_m[1] + (rows - 1 - r) * dy``
    (ENU metres, row 0 at the north edge). ``origin_m`` is the world position of the
    south-west sample ``(rows - 1, 0)``. Geographic grids have one ``dx`` per row
    (``dx = Δλ·R·cos φ``); world positions then use the mean ``dx`` (a local tangent plane).

    Attributes:
        elevation_m: ``(rows, cols)`` float32, row 0 north. Nodata cells hold a finite fill
            value (their nearest valid neighbour) so derivatives never see NaN; ``nodata``
            is authoritative.
        dx_m: ``(rows,)`` float64 east-west spacing of each row in metres.
        dy_m: north-south spacing in metres.
        origin_m: world ``(x, y)`` of the south-west sample in metres.
        nodata: ``(rows, cols)`` bool, True where there is no valid elevation.
        crs: the source CRS as WKT or ``EPSG:n`` text, or None for a synthetic map.
        transform: the source affine transform in GDAL order
            ``(x0, px_w, rot, y0, rot, px_h)`` in source CRS units, or None.
    """

    elevation_m: np.ndarray
    dx_m: np.ndarray
    dy_m: float
    origin_m: tuple[float, float] = (0.0, 0.0)
    nodata: np.ndarray = field(default=None)  # type: ignore[assignment]
    crs: str | None = None
    transform: tuple[float, float, float, float, float, float] | None = None

    def __post_init__(self) -> None:
        elev = np.asarray(self.elevation_m)
        if elev.ndim != 2 or elev.shape[0] < 2 or elev.shape[1] < 2:
            raise TerrainError(
                f"elevation_m must be a 2-D array of at least 2 x 2, got shape {elev.shape}"
            )
        rows, _ = elev.shape
        nodata = (
            np.zeros(elev.shape, bool) if self.nodata is None else np.asarray(self.nodata, bool)
        )
        if nodata.shape != elev.shape:
            raise TerrainError(
                f"nodata mask shape {nodata.shape} differs from elevation shape {elev.shape}"
            )
        bad = ~np.isfinite(elev) & ~nodata
        if bad.any():
            r, c = np.argwhere(bad)[0]
            raise TerrainError(
                f"elevation_m has {int(bad.sum())} non-finite values outside the nodata mask "
                f"(first at row {r}, col {c}); mark them as nodata or fix the source"
            )
        if nodata.all():
            raise TerrainError("every cell is nodata: the heightmap holds no valid elevation")
        dx = np.broadcast_to(np.asarray(self.dx_m, np.float64), (rows,)).copy()
        if not (np.isfinite(dx).all() and (dx > 0).all()):
            raise TerrainError(f"dx_m (cell size) must be finite and > 0 m, got {_num(dx.min())}")
        if not (np.isfinite(self.dy_m) and self.dy_m > 0):
            raise TerrainError(f"dy_m (cell size)={_num(self.dy_m)} must be finite and > 0 m")
        elev32 = _fill_nodata(elev.astype(np.float32, copy=True), nodata)
        if nodata is self.nodata:  # our own copy: never freeze (or share) the caller's mask
            nodata = nodata.copy()
        for arr in (elev32, dx, nodata):
            arr.setflags(write=False)
        object.__setattr__(self, "elevation_m", elev32)
        object.__setattr__(self, "dx_m", dx)
        object.__setattr__(self, "dy_m", float(self.dy_m))
        object.__setattr__(self, "nodata", nodata)
        object.__setattr__(self, "origin_m", (float(self.origin_m[0]), float(self.origin_m[1])))

    # construction -----------------------------------------------------------------------
    @classmethod
    def from_array(
        cls,
        elevation_m: np.ndarray,
        cell_size_m: float | tuple[float, float] = 1.0,
        *,
        nodata: np.ndarray | None = None,
        origin_m: tuple[float, float] = (0.0, 0.0),
        crs: str | None = None,
    ) -> Heightmap:
        """Build a heightmap from a ``(rows, cols)`` array, row 0 north.

        Args:
            elevation_m: elevation in metres.
            cell_size_m: one spacing for both axes, or ``(dx, dy)`` in metres.
            nodata: optional bool mask of cells without valid elevation.
            origin_m: world ``(x, y)`` of the south-west sample.
            crs: optional CRS text.
        """
        dx, dy = (cell_size_m, cell_size_m) if np.isscalar(cell_size_m) else cell_size_m
        return cls(np.asarray(elevation_m), np.float64(dx), float(dy), origin_m, nodata, crs)

    # geometry ---------------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)``."""
        return self.elevation_m.shape  # type: ignore[return-value]

    @property
    def cell_size_m(self) -> tuple[float, float]:
        """``(mean dx, dy)`` in metres."""
        return float(self.dx_m.mean()), self.dy_m

    @property
    def extent_m(self) -> tuple[float, float, float, float]:
        """World bounds ``(x_min, y_min, x_max, y_max)`` of the sample posts in metres."""
        rows, cols = self.shape
        dx, dy = self.cell_size_m
        x0, y0 = self.origin_m
        return x0, y0, x0 + (cols - 1) * dx, y0 + (rows - 1) * dy

    @property
    def size_m(self) -> tuple[float, float]:
        """``(width, height)`` of the sampled area in metres."""
        x0, y0, x1, y1 = self.extent_m
        return x1 - x0, y1 - y0

    @property
    def valid_range_m(self) -> tuple[float, float]:
        """``(min, max)`` elevation over valid cells in metres."""
        valid = self.elevation_m[~self.nodata]
        return float(valid.min()), float(valid.max())

    def xy_to_rc(
        self, x: np.ndarray | float, y: np.ndarray | float
    ) -> tuple[np.ndarray, np.ndarray]:
        """World metres to fractional ``(row, col)``; row 0 north."""
        dx, dy = self.cell_size_m
        x0, y0 = self.origin_m
        rows = self.shape[0]
        col = (np.asarray(x, np.float64) - x0) / dx
        row = (rows - 1) - (np.asarray(y, np.float64) - y0) / dy
        return row, col

    def rc_to_xy(
        self, row: np.ndarray | float, col: np.ndarray | float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Fractional ``(row, col)`` to world metres."""
        dx, dy = self.cell_size_m
        x0, y0 = self.origin_m
        rows = self.shape[0]
        x = x0 + np.asarray(col, np.float64) * dx
        y = y0 + ((rows - 1) - np.asarray(row, np.float64)) * dy
        return x, y

    def contains(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
        """True where world ``(x, y)`` lies inside the sampled extent."""
        x_min, y_min, x_max, y_max = self.extent_m
        x = np.asarray(x)
        y = np.asarray(y)
        return (x >= x_min) & (x <= x_max) & (y >= y_min) & (y <= y_max)

    def elevation_at(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
        """Bilinear elevation at world ``(x, y)`` in metres (clamped to the grid edge).

        Raises:
            TerrainError: if any point lies outside the extent.
        """
        if not np.all(self.contains(x, y)):
            raise TerrainError(f"point(s) outside the heightmap extent {self.extent_m}")
        row, col = self.xy_to_rc(x, y)
        return ndimage.map_coordinates(
            self.elevation_m.astype(np.float64),
            [np.atleast_1d(row), np.atleast_1d(col)],
            order=1,
            mode="nearest",
        ).reshape(np.shape(row))

    def nodata_at(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
        """True where the nearest sample to world ``(x, y)`` is nodata."""
        row, col = self.xy_to_rc(x, y)
        rows, cols = self.shape
        r = np.clip(np.rint(row).astype(int), 0, rows - 1)
        c = np.clip(np.rint(col).astype(int), 0, cols - 1)
        return self.nodata[r, c]

    # derived maps -----------------------------------------------------------------------
    def window(self, row0: int, col0: int, rows: int, cols: int) -> Heightmap:
        """Crop to a pixel window; the origin moves so world positions are kept."""
        n_rows, n_cols = self.shape
        if (
            rows < 2
            or cols < 2
            or row0 < 0
            or col0 < 0
            or row0 + rows > n_rows
            or col0 + cols > n_cols
        ):
            raise TerrainError(
                f"window (row0={row0}, col0={col0}, rows={rows}, cols={cols}) must lie inside "
                f"{n_rows} x {n_cols} and be at least 2 x 2"
            )
        x, y = self.rc_to_xy(row0 + rows - 1, col0)
        transform = None
        if self.transform is not None:
            a0, aw, ar, b0, br, bh = self.transform
            transform = (a0 + col0 * aw + row0 * ar, aw, ar, b0 + col0 * br + row0 * bh, br, bh)
        return Heightmap(
            self.elevation_m[row0 : row0 + rows, col0 : col0 + cols],
            self.dx_m[row0 : row0 + rows],
            self.dy_m,
            (float(x), float(y)),
            self.nodata[row0 : row0 + rows, col0 : col0 + cols],
            self.crs,
            transform,
        )

    def window_around(self, x: float, y: float, side_m: float) -> Heightmap:
        """A square window of about ``side_m`` metres centred on the post nearest world
        ``(x, y)``, clipped to the map (see :meth:`window`)."""
        rows, cols = self.shape
        dx, dy = self.cell_size_m
        r, c = self.xy_to_rc(x, y)
        half_c = math.ceil(side_m / 2.0 / dx)
        half_r = math.ceil(side_m / 2.0 / dy)
        c0 = max(0, round(float(c)) - half_c)
        r0 = max(0, round(float(r)) - half_r)
        c1 = min(cols, round(float(c)) + half_c + 1)
        r1 = min(rows, round(float(r)) + half_r + 1)
        return self.window(r0, c0, r1 - r0, c1 - c0)

    def resample(self, cell_size_m: float) -> Heightmap:
        """Resample bilinearly to a uniform metric cell size near ``cell_size_m`` (for physics).

        The new grid covers exactly the same extent (so the physics map and the analysis map
        agree to the edge): each axis gets the whole number of cells nearest to
        ``width / cell_size_m`` and its cell is ``width / n``. The cell size is therefore the
        request adjusted to tile the extent, e.g. 63 m at 2 m gives 32 cells of 1.96875 m;
        read the result's ``cell_size_m``. A cell is nodata when its nearest source sample is.
        The result is a projected (uniform ``dx``) map: it keeps ``crs`` text but not ``transform``.

        Raises:
            TerrainError: ``cell_size_m`` is not finite and > 0.
        """
        if not (np.isfinite(cell_size_m) and cell_size_m > 0):
            raise TerrainError(f"cell_size_m={_num(cell_size_m)} must be finite and > 0 m")
        width, height = self.size_m
        cols = max(2, round(width / cell_size_m) + 1)
        rows = max(2, round(height / cell_size_m) + 1)
        dx_new = width / (cols - 1)
        dy_new = height / (rows - 1)
        rr = np.linspace(0.0, self.shape[0] - 1, rows)
        cc = np.linspace(0.0, self.shape[1] - 1, cols)
        grid = np.meshgrid(rr, cc, indexing="ij")
        elev = ndimage.map_coordinates(self.elevation_m, grid, order=1, mode="nearest")
        nod = ndimage.map_coordinates(self.nodata.astype(np.uint8), grid, order=0, mode="nearest")
        return Heightmap(
            elev.astype(np.float32),
            np.float64(dx_new),
            dy_new,
            self.origin_m,
            nod.astype(bool),
            self.crs,
        )


def _num(value: object) -> object:
    """A plain number for messages: ``0.0``, not ``np.float64(0.0)``."""
    try:
        return float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return repr(value)


def _fill_nodata(elev: np.ndarray, nodata: np.ndarray) -> np.ndarray:
    """Replace nodata cells by their nearest valid neighbour so derivatives stay finite."""
    if not nodata.any():
        return elev
    _, (ri, ci) = ndimage.distance_transform_edt(nodata, return_indices=True)
    return elev[ri, ci]
