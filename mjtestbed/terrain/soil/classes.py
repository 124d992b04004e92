"""Soil- and moisture-aware mobility classes: NO_GO where the soil cannot carry the vehicle.

A traversable cell of a :class:`~mjtestbed.terrain.analysis.TerrainAnalysis` becomes NO_GO when
its rating cone index is below the vehicle's one-pass VCI (``RCI < VCI1``), or when its slope
exceeds the gradeability on that soil, ``atan(D/W(RCI - VCI1))`` (NRMM; see
:mod:`mjtestbed.terrain.soil.nrmm`). The firm-ground limit stays θ_max, so a cell NO_GO by slope
alone keeps that cause, and firm soil never changes a class.

With the footprint classifier (:mod:`mjtestbed.terrain.mobility`, the default) the soil's NO_GO
gets the slope classes' footprint margin too: a traversable cell within ``footprint_radius_m``
of a cell NO_GO by soil is NO_GO (cause ``soil_margin``), so a vehicle centred on a GO cell has
no part of its tracks on ground the soil cannot carry, as it has none on a slope above θ_max.
The map-edge band is already NO_GO by the slope classes. The point classifier judges each cell
alone.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy import ndimage

from mjtestbed.enums import TerrainClass
from mjtestbed.errors import TerrainError
from mjtestbed.terrain.analysis import TerrainAnalysis
from mjtestbed.terrain.soil import _kernels
from mjtestbed.terrain.soil.layer import SoilLayer, rci_at
from mjtestbed.terrain.soil.nrmm import (
    DRAWBAR_COEFFICIENTS,
    NrmmFigures,
    gradeability_deg,
    required_excess,
)

CAUSES = ("traversable", "nodata", "slope", "soil_strength", "soil_slope", "soil_margin")
"""NO_GO cause codes of :attr:`SoilClasses.cause` (index = code): ``slope`` is NO_GO in the
slope-only classes (θ > θ_max; with the footprint classifier also its relief and map-edge
rules), ``soil_strength`` RCI < VCI1, ``soil_slope`` steeper than the gradeability on the soil,
``soil_margin`` (footprint classifier) within the footprint radius of a ``soil_strength`` or
``soil_slope`` cell."""


@dataclass(frozen=True, eq=False)
class SoilClasses:
    """The soil part of a soil-aware analysis.

    Attributes:
        layer: the soil layer the classes read.
        vehicle: the vehicle's NRMM figures.
        cause: ``(rows, cols)`` uint8 codes of :data:`CAUSES` (0 for traversable cells).
        firm_limit_deg: θ_max, the gradeability on firm ground.
        cause_counts: ``(len(CAUSES),)`` int64 cells by cause code (None: count them).
    """

    layer: SoilLayer
    vehicle: NrmmFigures
    cause: np.ndarray
    firm_limit_deg: float
    cause_counts: np.ndarray | None = None

    def no_go_by_cause(self) -> dict[str, float]:
        """Share of all cells NO_GO for each cause (they sum to the NO_GO fraction)."""
        counts = self.cause_counts
        if counts is None:
            counts = np.bincount(self.cause.ravel(), minlength=len(CAUSES))
        n = self.cause.size
        return {name: float(counts[k] / n) for k, name in enumerate(CAUSES) if k}

    def gradeability_by_type(self) -> dict[str, dict[str, float]]:
        """Gradeability (deg) on each soil type: dry, at the layer's median wetness, saturated."""
        table = self.layer.table
        w50 = self.layer.median_wetness()
        out = {}
        for name in table.types:
            row = {}
            for label, w in (("dry", 0.0), ("median", w50), ("saturated", 1.0)):
                x = rci_at(table, name, w) - self.vehicle.vci1
                row[label] = (
                    0.0
                    if x < 0
                    else float(
                        gradeability_deg(x, self.vehicle.contact_pressure_psi, self.firm_limit_deg)
                    )
                )
            row["rci_dry_psi"] = rci_at(table, name, 0.0)
            row["rci_saturated_psi"] = rci_at(table, name, 1.0)
            out[name] = row
        return {"median_wetness": w50, "types": out}

    def summary(self) -> dict:
        """The ``soil`` object of ``summary.json``."""
        return {
            **self.layer.summary(),
            "vehicle": self.vehicle.to_dict(),
            "no_go_by_cause": self.no_go_by_cause(),
            "gradeability_deg": self.gradeability_by_type(),
        }


def apply_soil(
    analysis: TerrainAnalysis, layer: SoilLayer, vehicle: NrmmFigures
) -> TerrainAnalysis:
    """The analysis with soil-aware classes (a new object; ``analysis`` is unchanged).

    The slope compared is the analysis' mobility slope (point or footprint). Key terrain and
    corridor keep their rule on the cells that stay traversable. With the footprint classifier,
    cells within ``analysis.footprint_radius_m`` of a soil NO_GO cell are NO_GO too
    (``soil_margin``, see the module docstring).

    Raises:
        TerrainError: the layer's shape differs from the analysis'.
    """
    if layer.type_code.shape != analysis.shape:
        raise TerrainError(
            f"soil layer shape {layer.type_code.shape} differs from the terrain {analysis.shape}"
        )
    if analysis.soil is not None:
        raise TerrainError(
            "the analysis already has a soil layer; apply soil to the slope-only one"
        )
    kind = "low" if vehicle.contact_pressure_psi < 4.0 else "high"
    a, b, c = DRAWBAR_COEFFICIENTS[kind]
    classes, cause, counts = _kernels.soil_classes(
        np.ascontiguousarray(analysis.classes),
        np.ascontiguousarray(analysis.mobility_slope_deg, np.float32),
        np.ascontiguousarray(analysis.nodata),
        np.ascontiguousarray(layer.rci, np.float32),
        float(vehicle.vci1),
        a,
        b,
        c,
        float(
            required_excess(
                np.tan(np.radians(analysis.slope_max_deg)), vehicle.contact_pressure_psi
            )
        ),
    )
    counts = np.concatenate([counts, np.zeros(len(CAUSES) - counts.size, counts.dtype)])
    if analysis.classifier == "footprint" and analysis.footprint_radius_m > 0.0:
        _soil_margin(analysis, classes, cause, counts)
    soil = SoilClasses(layer, vehicle, cause, float(analysis.slope_max_deg), counts)
    return replace(analysis, classes=classes, soil=soil)


_STRENGTH, _SOIL_SLOPE, _MARGIN = (CAUSES.index(k) for k in CAUSES[3:])


def _soil_margin(
    analysis: TerrainAnalysis, classes: np.ndarray, cause: np.ndarray, counts: np.ndarray
) -> None:
    """In place: traversable cells within the footprint disk of a soil NO_GO cell become NO_GO
    (cause ``soil_margin``), as :func:`~mjtestbed.terrain.mobility.mobility_analysis` keeps the
    footprint clear of slope NO_GO. Only the bounding box of the soil NO_GO cells (plus the
    disk) is dilated."""
    from mjtestbed.terrain.mobility import footprint_disk

    soil_no_go = (cause == _STRENGTH) | (cause == _SOIL_SLOPE)
    rows, cols = (
        np.nonzero(np.any(soil_no_go, axis=1))[0],
        np.nonzero(np.any(soil_no_go, axis=0))[0],
    )
    if rows.size == 0:
        return
    disk = footprint_disk(analysis.heightmap, analysis.footprint_radius_m)
    hr, hc = disk.shape[0] // 2, disk.shape[1] // 2
    box = (
        slice(max(rows[0] - hr, 0), rows[-1] + hr + 1),
        slice(max(cols[0] - hc, 0), cols[-1] + hc + 1),
    )
    near = ndimage.binary_dilation(soil_no_go[box], structure=disk) & (cause[box] == 0)
    n = int(np.count_nonzero(near))
    if n:
        classes[box][near] = TerrainClass.NO_GO
        cause[box][near] = _MARGIN
        counts[_MARGIN] += n
        counts[0] -= n


__all__ = ["CAUSES", "SoilClasses", "apply_soil"]
