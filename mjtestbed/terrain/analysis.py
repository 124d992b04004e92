"""Terrain analysis: slope field (central differences or Horn), mobility classes, statistics."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from mjtestbed.enums import TerrainClass
from mjtestbed.errors import ConfigError, TerrainError
from mjtestbed.terrain.heightmap import Heightmap


def _fused():
    """The numba kernels module, imported on first use (numba's import costs ~0.5 s), or None
    when numba is missing (the numpy path then answers, 3-4x slower)."""
    global _KERNELS
    if _KERNELS is None:
        try:
            from mjtestbed.terrain import _kernels
        except ImportError:  # pragma: no cover
            _KERNELS = False
        else:
            _KERNELS = _kernels
    return _KERNELS or None


_KERNELS = None

SlopeMethod = Literal["central", "horn"]
METHODS: tuple[str, ...] = ("central", "horn")

_NO_GO = np.uint8(TerrainClass.NO_GO)
_KEY = np.uint8(TerrainClass.KEY_TERRAIN)
_CORRIDOR = np.uint8(TerrainClass.MOBILITY_CORRIDOR)


def _check_method(method: str) -> None:
    if method not in METHODS:
        raise ConfigError(f"method={method!r} is not one of {', '.join(METHODS)}")


def _check_thresholds(slope_max_deg: float, key_percentile: float) -> None:
    if not (np.isfinite(slope_max_deg) and 0.0 < slope_max_deg < 90.0):
        raise ConfigError(f"slope_max_deg={slope_max_deg!r} must be in (0, 90) degrees")
    if not (np.isfinite(key_percentile) and 0.0 <= key_percentile <= 100.0):
        raise ConfigError(f"key_percentile={key_percentile!r} must be in [0, 100]")


# --------------------------------------------------------------------------------------------
# gradients
# --------------------------------------------------------------------------------------------
def _gradient_sq_central(elev: np.ndarray, dx: np.ndarray, dy: float) -> np.ndarray:
    """``|∇E|²`` by central differences (one-sided at the edges), float32, preallocated."""
    rows, cols = elev.shape
    gx = np.empty((rows, cols), np.float32)
    gy = np.empty((rows, cols), np.float32)
    # x: (E[c+1] - E[c-1]) / 2dx inside; (E[1] - E[0]) / dx at the edges (stored doubled so that
    # one scale 1 / 2dx applies to every column).
    np.subtract(elev[:, 2:], elev[:, :-2], out=gx[:, 1:-1])
    np.subtract(elev[:, 1], elev[:, 0], out=gx[:, 0])
    np.subtract(elev[:, -1], elev[:, -2], out=gx[:, -1])
    gx[:, 0] *= 2.0
    gx[:, -1] *= 2.0
    gx *= (0.5 / dx).astype(np.float32)[:, None]
    np.subtract(elev[2:, :], elev[:-2, :], out=gy[1:-1, :])
    np.subtract(elev[1, :], elev[0, :], out=gy[0, :])
    np.subtract(elev[-1, :], elev[-2, :], out=gy[-1, :])
    gy[0, :] *= 2.0
    gy[-1, :] *= 2.0
    gy *= np.float32(0.5 / dy)
    np.multiply(gx, gx, out=gx)
    np.multiply(gy, gy, out=gy)
    gx += gy
    return gx


def _gradient_sq_horn(elev: np.ndarray, dx: np.ndarray, dy: float) -> np.ndarray:
    """``|∇E|²`` by Horn's 3x3 method (GDAL ``gdaldem slope``), float32.

    The border is padded by linear extrapolation (``2 E[0] - E[1]``), which is exact for planes,
    so the edge cells get a one-sided estimate instead of a biased one.
    """
    z = np.pad(elev.astype(np.float32), 1, mode="reflect", reflect_type="odd")
    a, b, c = z[:-2, :-2], z[:-2, 1:-1], z[:-2, 2:]
    d, f = z[1:-1, :-2], z[1:-1, 2:]
    g, h, i = z[2:, :-2], z[2:, 1:-1], z[2:, 2:]
    gx = (c + 2.0 * f + i) - (a + 2.0 * d + g)
    gx *= (1.0 / (8.0 * dx)).astype(np.float32)[:, None]
    gy = (g + 2.0 * h + i) - (a + 2.0 * b + c)
    gy *= np.float32(1.0 / (8.0 * dy))
    np.multiply(gx, gx, out=gx)
    np.multiply(gy, gy, out=gy)
    gx += gy
    return gx


def gradient_sq(hm: Heightmap, method: str = "central") -> np.ndarray:
    """Squared gradient magnitude ``|∇E|²`` (dimensionless), ``(rows, cols)`` float32."""
    _check_method(method)
    fn = _gradient_sq_central if method == "central" else _gradient_sq_horn
    return fn(hm.elevation_m, hm.dx_m, hm.dy_m)


def slope_deg(hm: Heightmap, method: str = "central") -> np.ndarray:
    """Slope angle ``θ = atan(|∇E|)`` in degrees (paper eq. 1-3).

    Args:
        hm: the heightmap (metric ``dx`` per row, ``dy``).
        method: ``"central"`` (central differences, one-sided at the edges) or ``"horn"``.

    Returns:
        ``(rows, cols)`` float32 degrees in ``[0, 90)``, row 0 north, never NaN.
    """
    g2 = gradient_sq(hm, method)
    np.sqrt(g2, out=g2)
    np.arctan(g2, out=g2)
    g2 *= np.float32(180.0 / np.pi)
    return g2


# --------------------------------------------------------------------------------------------
# analysis
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class TerrainAnalysis:
    """The result of :func:`analyze`.

    Attributes:
        slope_deg: ``(rows, cols)`` float32 slope in degrees, row 0 north.
        classes: ``(rows, cols)`` uint8 :class:`~mjtestbed.enums.TerrainClass` codes.
        slope_max_deg: θ_max; cells steeper than this (or nodata) are NO_GO.
        key_percentile: k of the key-terrain threshold P_k.
        key_threshold_m: P_k, the k-th percentile of all valid elevations (metres).
        method: ``"central"`` or ``"horn"``.
        heightmap: the analysed map.
        classifier: ``"point"`` (the paper's per-cell classes) or ``"footprint"`` (see
            :mod:`mjtestbed.terrain.mobility`).
        footprint_radius_m: radius of the footprint disk, metres (0 for ``point``).
        footprint_method: ``"plane"`` or ``"max"`` (None for ``point``).
        footprint_slope_deg: ``(rows, cols)`` float32 footprint slope in degrees (None for
            ``point``).
        soil: None for the slope-only classes (the default, the paper's); with a soil layer a
            :class:`mjtestbed.terrain.soil.SoilClasses` (see
            :func:`mjtestbed.terrain.soil.apply_soil`), and ``summary()`` gains a ``soil`` key.
    """

    slope_deg: np.ndarray
    classes: np.ndarray
    slope_max_deg: float
    key_percentile: float
    key_threshold_m: float
    method: str
    heightmap: Heightmap
    classifier: str = "point"
    footprint_radius_m: float = 0.0
    footprint_method: str | None = None
    footprint_slope_deg: np.ndarray | None = None
    soil: object | None = None

    @property
    def mobility_slope_deg(self) -> np.ndarray:
        """The slope the classes compare with θ_max: footprint slope, or the point slope."""
        return self.slope_deg if self.footprint_slope_deg is None else self.footprint_slope_deg

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)``."""
        return self.classes.shape  # type: ignore[return-value]

    @property
    def traversable(self) -> np.ndarray:
        """``(rows, cols)`` bool: not NO_GO (valid and θ ≤ θ_max)."""
        return self.classes != _NO_GO

    @property
    def nodata(self) -> np.ndarray:
        """``(rows, cols)`` bool nodata mask of the heightmap."""
        return self.heightmap.nodata

    def mask(self, *classes: TerrainClass | int) -> np.ndarray:
        """``(rows, cols)`` bool: cells whose class is one of ``classes``."""
        if not classes:
            raise ConfigError("mask() needs at least one TerrainClass")
        out = self.classes == np.uint8(TerrainClass(classes[0]))
        for cls in classes[1:]:
            out |= self.classes == np.uint8(TerrainClass(cls))
        return out

    def fraction(self, *classes: TerrainClass | int) -> float:
        """Share of all cells in ``classes`` (0..1)."""
        return float(self.mask(*classes).mean())

    @property
    def c_free(self) -> float:
        """Traversable share of all cells (paper's C_free), 0..1."""
        return float(np.count_nonzero(self.classes != _NO_GO) / self.classes.size)

    def slope_at(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
        """Slope in degrees of the nearest cell to world ``(x, y)``."""
        r, c = self._nearest_rc(x, y)
        return self.slope_deg[r, c]

    def class_at(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
        """uint8 class of the nearest cell to world ``(x, y)``."""
        r, c = self._nearest_rc(x, y)
        return self.classes[r, c]

    def _nearest_rc(self, x: np.ndarray | float, y: np.ndarray | float):
        row, col = self.heightmap.xy_to_rc(x, y)
        rows, cols = self.shape
        r = np.clip(np.rint(row).astype(np.intp), 0, rows - 1)
        c = np.clip(np.rint(col).astype(np.intp), 0, cols - 1)
        return r, c

    def summary(self) -> dict:
        """Summary statistics (the ``mjtestbed terrain analyze --json`` object).

        Keys: ``shape``, ``cell_size_m`` [mean dx, dy], ``nodata_fraction``, ``fractions``
        (``NO_GO``, ``KEY_TERRAIN``, ``MOBILITY_CORRIDOR``, shares of all cells), ``slope_deg``
        (``mean``, ``p50``, ``p95``, ``max`` over valid cells), ``elevation_m`` (``min``,
        ``max`` over valid cells), ``c_free``, ``slope_max_deg``, ``key_percentile``,
        ``key_threshold_m``, ``method``, ``classifier``, ``footprint_radius_m``,
        ``footprint_method``; and ``soil`` only when a soil layer classified the cells.
        """
        hm = self.heightmap
        counts = np.bincount(self.classes.ravel(), minlength=3)
        n = self.classes.size
        valid = ~hm.nodata
        s = self.slope_deg[valid] if hm.nodata.any() else self.slope_deg.ravel()
        p50, p95 = np.percentile(s, [50.0, 95.0])
        z_min, z_max = hm.valid_range_m
        out = {
            "shape": [int(self.shape[0]), int(self.shape[1])],
            "cell_size_m": [float(hm.cell_size_m[0]), float(hm.cell_size_m[1])],
            "nodata_fraction": float(np.count_nonzero(hm.nodata) / n),
            "fractions": {tc.name: float(counts[int(tc)] / n) for tc in TerrainClass},
            "c_free": float(1.0 - counts[int(TerrainClass.NO_GO)] / n),
            "slope_deg": {
                "mean": float(s.mean(dtype=np.float64)),
                "p50": float(p50),
                "p95": float(p95),
                "max": float(s.max()),
            },
            "elevation_m": {"min": z_min, "max": z_max},
            "slope_max_deg": float(self.slope_max_deg),
            "key_percentile": float(self.key_percentile),
            "key_threshold_m": float(self.key_threshold_m),
            "method": self.method,
            "classifier": self.classifier,
            "footprint_radius_m": float(self.footprint_radius_m),
            "footprint_method": self.footprint_method,
        }
        if self.soil is not None:
            out["soil"] = self.soil.summary()
        return out


def _percentile_valid(elev: np.ndarray, nodata: np.ndarray, q: float) -> float:
    """``np.percentile(elev[~nodata], q)`` (linear interpolation) via two partial sorts."""
    values = elev[~nodata] if nodata.any() else elev.ravel().copy()
    n = values.size
    h = (n - 1) * (q / 100.0)
    lo = int(np.floor(h))
    hi = min(lo + 1, n - 1)
    values.partition((lo, hi) if hi != lo else lo)
    a = float(values[lo])
    b = float(values[hi])
    return a + (h - lo) * (b - a)


def _f32_at_least(value: float) -> np.float32:
    """Smallest float32 ``t >= value``: ``e >= t`` equals ``e >= value`` for any float32 ``e``."""
    t = np.float32(value)
    if float(t) < value:
        t = np.nextafter(t, np.float32(np.inf))
    return t


def analyze(
    hm: Heightmap,
    slope_max_deg: float = 30.0,
    key_percentile: float = 80.0,
    method: str = "central",
    *,
    use_numba: bool = True,
) -> TerrainAnalysis:
    """Slope field and mobility classes (paper section 4).

    Classes (mutually exclusive, covering the map):

    * ``NO_GO``: θ > θ_max, or nodata.
    * ``KEY_TERRAIN``: traversable and ``E ≥ P_k``, where ``P_k`` is the k-th percentile of
      **all valid** elevations (not only the traversable ones). So at P95 the key-terrain share is
      about 5 % × C_free of the map when elevation and slope are independent (paper: 1.4 % at
      C_free 27.6 %).
    * ``MOBILITY_CORRIDOR``: the other traversable cells.

    The NO_GO test compares ``|∇E|² > tan²θ_max`` so it is exact at the threshold and does not
    depend on the rounding of the degree field.

    Args:
        hm: the heightmap.
        slope_max_deg: θ_max in degrees, in (0, 90).
        key_percentile: k in [0, 100].
        method: ``"central"`` or ``"horn"``.
        use_numba: use the fused numba kernel when numba is installed (default); False runs the
            preallocated numpy path (same classes, slope equal within 1e-4 deg).

    Raises:
        ConfigError: a threshold or the method is out of range.
    """
    _check_method(method)
    _check_thresholds(slope_max_deg, key_percentile)
    tan2 = float(np.tan(np.radians(slope_max_deg)) ** 2)
    kernels = _fused() if use_numba else None
    if kernels is not None:
        slope, classes, threshold = kernels.analyze_fused(
            hm.elevation_m, hm.dx_m, hm.dy_m, hm.nodata, tan2, key_percentile, method
        )
    else:
        slope, classes, threshold = _analyze_numpy(hm, tan2, key_percentile, method)
    return TerrainAnalysis(
        slope_deg=slope,
        classes=classes,
        slope_max_deg=float(slope_max_deg),
        key_percentile=float(key_percentile),
        key_threshold_m=float(threshold),
        method=method,
        heightmap=hm,
    )


def classify(
    slope_deg: np.ndarray,
    elevation_m: np.ndarray,
    nodata: np.ndarray | None = None,
    slope_max_deg: float = 30.0,
    key_percentile: float = 80.0,
) -> tuple[np.ndarray, float]:
    """Classes from a given slope field (the rule of :func:`analyze`, applied to degrees).

    Args:
        slope_deg: ``(rows, cols)`` slope in degrees.
        elevation_m: ``(rows, cols)`` elevation in metres.
        nodata: optional ``(rows, cols)`` bool mask; nodata cells are NO_GO and are left out of
            the percentile.
        slope_max_deg: θ_max; cells with ``slope_deg > slope_max_deg`` are NO_GO.
        key_percentile: k of P_k over all valid elevations.

    Returns:
        ``(classes, P_k)``: ``(rows, cols)`` uint8 TerrainClass codes and the threshold (m).
    """
    _check_thresholds(slope_max_deg, key_percentile)
    slope_deg = np.asarray(slope_deg)
    elev = np.asarray(elevation_m, np.float32)
    if slope_deg.shape != elev.shape:
        raise TerrainError(f"slope shape {slope_deg.shape} differs from elevation {elev.shape}")
    nodata = np.zeros(elev.shape, bool) if nodata is None else np.asarray(nodata, bool)
    if nodata.all():
        raise TerrainError("every cell is nodata: no valid elevation to classify")
    threshold = _percentile_valid(elev, nodata, key_percentile)
    classes = np.where(elev >= _f32_at_least(threshold), _KEY, _CORRIDOR)
    classes[(slope_deg > slope_max_deg) | nodata] = _NO_GO
    return classes, threshold


def _analyze_numpy(
    hm: Heightmap, tan2: float, key_percentile: float, method: str
) -> tuple[np.ndarray, np.ndarray, float]:
    """The preallocated, in-place numpy path (used when numba is not installed)."""
    g2 = gradient_sq(hm, method)
    no_go = g2 > np.float32(tan2)
    no_go |= hm.nodata
    threshold = _percentile_valid(hm.elevation_m, hm.nodata, key_percentile)
    classes = np.where(hm.elevation_m >= _f32_at_least(threshold), _KEY, _CORRIDOR)
    classes[no_go] = _NO_GO
    np.sqrt(g2, out=g2)
    np.arctan(g2, out=g2)
    g2 *= np.float32(180.0 / np.pi)
    return g2, classes, threshold


def analyze_reference(
    hm: Heightmap, slope_max_deg: float = 30.0, key_percentile: float = 80.0
) -> tuple[np.ndarray, np.ndarray]:
    """Plain numpy reference (central differences): ``(slope_deg, classes)``.

    ``np.gradient``, ``arctan``, ``hypot``, nested ``where`` and ``np.percentile``, as the paper
    describes; used by the tests and ``benchmarks/terrain.py`` as the baseline.
    """
    elev = hm.elevation_m
    gy, gx = np.gradient(elev, hm.dy_m, axis=0), np.gradient(elev, axis=1)
    gx = gx / hm.dx_m[:, None]
    slope = np.degrees(np.arctan(np.hypot(gx, gy)))
    valid = ~hm.nodata
    p_k = np.percentile(elev[valid], key_percentile)
    classes = np.where(
        (slope > slope_max_deg) | hm.nodata,
        TerrainClass.NO_GO,
        np.where(elev >= p_k, TerrainClass.KEY_TERRAIN, TerrainClass.MOBILITY_CORRIDOR),
    ).astype(np.uint8)
    return slope.astype(np.float32), classes
