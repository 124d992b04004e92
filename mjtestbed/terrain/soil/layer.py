"""The soil layer: per-cell USCS type, wetness and strength (RCI) beside a heightmap."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy import ndimage

from mjtestbed.errors import TerrainError
from mjtestbed.terrain.heightmap import Heightmap
from mjtestbed.terrain.soil import _kernels
from mjtestbed.terrain.soil.moisture import wetness_after
from mjtestbed.terrain.soil.table import SoilClimate, SoilTable

NO_SOIL = 0
"""Type code of cells without soil (nodata)."""
STATS_STRIDE = 4
"""Summary percentiles use every 4th row and column (1/16 of the cells, ~60k at 1000^2)."""
TWI_CELL_M = 8.0
"""Scale of the wetness index, metres: the DEM is averaged to blocks of about this size first."""
TWI_SMOOTH_BLOCKS = 3
"""The block index is averaged over 3 x 3 blocks (D8 routing is noisy cell to cell)."""


@dataclass(frozen=True, eq=False)
class SoilLayer:
    """Soil of every cell of a heightmap.

    Attributes:
        type_code: ``(rows, cols)`` uint8 codes of ``table.types`` (0 on nodata), row 0 north.
        wetness: ``(rows, cols)`` float32 moisture state w in [0, 1] (0 dry, 1 saturated).
        rci: ``(rows, cols)`` float32 rating cone index, psi (0 on nodata).
        table: the soil table the codes and strengths come from.
        climate: name of the soil climate.
        source: ``"procedural"``, ``"classes:<file>"`` or ``"texture:<files>"``.
        type_counts: ``(256,)`` int64 cells by type code (counted on the fly; None: count).
    """

    type_code: np.ndarray
    wetness: np.ndarray
    rci: np.ndarray
    table: SoilTable
    climate: str
    source: str
    type_counts: np.ndarray | None = None

    @property
    def climate_preset(self) -> SoilClimate:
        """The climate's parameters (storage, drying time, ...)."""
        return self.table.climate(self.climate)

    @property
    def ci(self) -> np.ndarray:
        """``(rows, cols)`` float32 cone index CI = RCI / RI, psi."""
        ri = self.table.lut("remolding_index")
        ri[0] = 1.0
        return (self.rci / ri[self.type_code]).astype(np.float32)

    def with_wetness(self, wetness: np.ndarray) -> SoilLayer:
        """The same soil at another moisture state (strength recomputed)."""
        w = np.asarray(wetness, np.float32)
        if w.shape != self.type_code.shape:
            raise TerrainError(
                f"wetness shape {w.shape} differs from the soil {self.type_code.shape}"
            )
        w = np.where(self.type_code == NO_SOIL, np.float32(0.0), w).astype(np.float32)
        return replace(self, wetness=w, rci=rci_of(self.type_code, w, self.table))

    def after_weather(self, rain_mm_h: list[float] | np.ndarray, dt_h: float) -> SoilLayer:
        """The layer after steps of ``dt_h`` hours with these rain rates (mm/h), by the climate's
        moisture model (:func:`mjtestbed.terrain.soil.moisture.step_wetness`)."""
        clim = self.climate_preset
        w = wetness_after(self.wetness, rain_mm_h, dt_h, clim.storage_mm, clim.drying_e_fold_h)
        return self.with_wetness(w)

    def _counts(self) -> np.ndarray:
        if self.type_counts is not None:
            return self.type_counts
        return np.bincount(self.type_code.ravel(), minlength=256)

    def type_fractions(self) -> dict[str, float]:
        """Share of all cells by type name (``none`` for nodata)."""
        counts = self._counts()
        n = self.type_code.size
        out = {name: float(counts[t.code] / n) for name, t in self.table.types.items()}
        if counts[NO_SOIL]:
            out["none"] = float(counts[NO_SOIL] / n)
        return out

    def summary(self) -> dict:
        """``source``, ``climate``, ``type_fractions``, ``wetness`` (exact mean; p5/p50/p95 of
        every ``STATS_STRIDE``-th row and column) and ``rci_psi`` (the same percentiles)."""
        n_soil = self.type_code.size - int(self._counts()[NO_SOIL])
        mean_w = float(self.wetness.sum(dtype=np.float64) / max(n_soil, 1))  # 0 on no soil
        w, rci = self._sample(self.wetness), self._sample(self.rci)
        w5, w50, w95 = (float(v) for v in np.percentile(w, [5, 50, 95]))
        r5, r50, r95 = (float(v) for v in np.percentile(rci, [5, 50, 95]))
        return {
            "source": self.source,
            "climate": self.climate,
            "table": self.table.description,
            "type_fractions": self.type_fractions(),
            "wetness": {"mean": mean_w, "p5": w5, "p50": w50, "p95": w95},
            "rci_psi": {"p5": r5, "p50": r50, "p95": r95},
        }

    def median_wetness(self) -> float:
        """The median wetness of the soil cells (of every ``STATS_STRIDE``-th row and column)."""
        return float(np.median(self._sample(self.wetness)))

    def _sample(self, arr: np.ndarray) -> np.ndarray:
        """``arr`` on the soil cells of every ``STATS_STRIDE``-th row and column (all the soil
        cells when that sample holds none)."""
        s = np.s_[::STATS_STRIDE, ::STATS_STRIDE]
        out = arr[s][self.type_code[s] != NO_SOIL]
        return out if out.size else arr[self.type_code != NO_SOIL]


def strength_luts(table: SoilTable) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(ln CI_dry, ln CI_saturated, RI)`` as 256-entry float32 lookups by type code."""
    ln_dry = np.log(np.nan_to_num(table.lut("ci_dry"), nan=1.0)).astype(np.float32)
    ln_sat = np.log(np.nan_to_num(table.lut("ci_saturated"), nan=1.0)).astype(np.float32)
    ri = np.nan_to_num(table.lut("remolding_index"), nan=0.0).astype(np.float32)
    return ln_dry, ln_sat, ri


def rci_of(type_code: np.ndarray, wetness: np.ndarray, table: SoilTable) -> np.ndarray:
    """``(rows, cols)`` float32 RCI = RI exp((1 - w) ln CI_dry + w ln CI_saturated), psi."""
    ln_dry, ln_sat, ri = strength_luts(table)
    return _kernels.strength(
        np.ascontiguousarray(type_code, np.uint8),
        np.ascontiguousarray(wetness, np.float32),
        ln_dry,
        ln_sat,
        ri,
    )


def rci_at(table: SoilTable, name: str, wetness: float) -> float:
    """RCI (psi) of one type at one moisture state."""
    t = table.types[name]
    w = float(wetness)
    return float(
        t.remolding_index * np.exp((1 - w) * np.log(t.ci_dry) + w * np.log(t.ci_saturated))
    )


def twi_blocks(hm: Heightmap, cell_m: float = TWI_CELL_M) -> tuple[np.ndarray, int]:
    """The standardised topographic wetness index on blocks of ``k x k`` cells: ``(z, k)``.

    The DEM is averaged to blocks of about ``cell_m`` metres (``k`` cells a side; 1 on coarse
    DEMs), the TWI computed there by D8, blocks without valid cells given their nearest valid
    neighbour's, averaged over ``TWI_SMOOTH_BLOCKS`` blocks, standardised (mean 0, standard
    deviation 1 over the valid blocks) and returned as a float32 grid whose post (i, j) is the
    centre of block (i, j). Soil bodies are mapped at tens of metres,
    and D8 on a fine DEM draws one-cell channels instead.
    """
    dx, dy = hm.cell_size_m
    k = max(1, round(cell_m / min(dx, dy)))
    rows, cols = hm.shape
    nodata = np.ascontiguousarray(hm.nodata)
    if k > 1 and min(rows, cols) // k >= 3:
        elev, empty = _kernels.block_mean(np.ascontiguousarray(hm.elevation_m), nodata, k)
        n_blocks = elev.shape[0]
        dx_rows = np.array([hm.dx_m[i * k : (i + 1) * k].mean() * k for i in range(n_blocks)])
        dy_b = float(hm.dy_m) * k
    else:
        k, elev, empty = 1, np.ascontiguousarray(hm.elevation_m), nodata
        dx_rows, dy_b = hm.dx_m, float(hm.dy_m)
    t = _kernels.twi(elev, dx_rows, dy_b, empty, bool(empty.any()))
    valid = ~empty
    if empty.any():
        _, (ri, ci) = ndimage.distance_transform_edt(empty, return_indices=True)
        t = t[ri, ci]
    # D8 sends each cell's flow to one neighbour, so the index is noisy cell to cell
    t = ndimage.uniform_filter(t, size=TWI_SMOOTH_BLOCKS, mode="nearest")
    mu, sd = float(t[valid].mean()), float(t[valid].std())
    t -= np.float32(mu)
    t *= np.float32(1.0 / sd if sd > 0 else 1.0)
    return np.ascontiguousarray(t, np.float32), k


def twi_z(hm: Heightmap, cell_m: float = TWI_CELL_M) -> np.ndarray:
    """``(rows, cols)`` float32 standardised TWI on the DEM's grid (NaN on nodata): the block
    grid of :func:`twi_blocks` interpolated bilinearly."""
    z, k = twi_blocks(hm, cell_m)
    return _kernels.upsample(z, hm.shape[0], hm.shape[1], k, np.ascontiguousarray(hm.nodata))


def layer_from_codes(
    hm: Heightmap, type_code: np.ndarray, table: SoilTable, climate: str, source: str
) -> SoilLayer:
    """A layer from given type codes: wetness from the climate and the TWI, then strength.

    Raises:
        TerrainError: a code the table does not know, a valid DEM cell without soil, or a shape
            that differs from ``hm``.
    """
    clim = table.climate(climate)
    codes = np.asarray(type_code, np.uint8)
    if codes.shape != hm.shape:
        raise TerrainError(f"soil type raster shape {codes.shape} differs from the DEM {hm.shape}")
    codes = np.where(hm.nodata, np.uint8(NO_SOIL), codes)
    known = np.zeros(256, bool)
    known[[t.code for t in table.types.values()]] = True
    bad = ~known[codes] & ~hm.nodata
    if bad.any():
        r, c = np.argwhere(bad)[0]
        what = "no soil" if codes[r, c] == NO_SOIL else f"code {int(codes[r, c])}"
        raise TerrainError(
            f"soil type {what} at DEM cell (row {r}, col {c}) is not in the soil table "
            f"(codes {sorted(table.name_by_code())})"
        )
    z, k = twi_blocks(hm)
    gain, base = np.float32(clim.wetness_twi_gain), np.float32(clim.wetness_base)
    w, rci, counts = _kernels.wet_strength(z, k, codes, gain, base, *strength_luts(table))
    return SoilLayer(codes, w, rci, table, climate, source, counts)


__all__ = [
    "NO_SOIL",
    "SoilLayer",
    "layer_from_codes",
    "rci_at",
    "rci_of",
    "twi_blocks",
    "twi_z",
]
