"""The kinematic vehicle's measured gradeability on each soil and moisture state, beside the
classes' limit ``min(atan(D/W), θ_max)`` (``docs/soil.md``, "The vehicle on soil").

A climb is the rule of :func:`mjtestbed.physics.climb.climb` on the kinematic twin: a planar
ramp of uniform soil, the vehicle at rest facing up-slope and commanded ``speed_mps`` for
``duration_s``; it climbed when it advanced at least ``min_progress`` of the commanded distance
and was never immobilised. The gradeability is bisected to ``tol_deg``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mjtestbed.kernel.backends import KinematicBackend
from mjtestbed.physics.climb import ramp_heightmap
from mjtestbed.terrain.analysis import TerrainAnalysis, analyze
from mjtestbed.terrain.heightmap import Heightmap
from mjtestbed.terrain.soil import SoilLayer, SoilTable, analyze_soil, load_soil_table
from mjtestbed.terrain.soil.layer import rci_of
from mjtestbed.terrain.soil.traction import SoilTraction

RAMP_M = 120.0
START = (20.0, 8.0, 0.0)
MOISTURE = {"dry": 0.0, "w = 0.5": 0.5, "saturated": 1.0}
"""The moisture states of the published table."""


def uniform_soil(hm: Heightmap, table: SoilTable, soil: str, wetness: float) -> SoilLayer:
    """A layer of one soil type at one moisture state on every cell of ``hm``."""
    codes = np.full(hm.shape, table.types[soil].code, np.uint8)
    wet = np.full(hm.shape, wetness, np.float32)
    return SoilLayer(codes, wet, rci_of(codes, wet, table), table, "temperate", "uniform")


def soil_ramp(grade_deg: float, table: SoilTable, soil: str, wetness: float) -> TerrainAnalysis:
    """The soil-aware analysis of a ramp rising east at ``grade_deg`` of uniform soil."""
    hm = ramp_heightmap(grade_deg, length_m=RAMP_M)
    return analyze_soil(analyze(hm), uniform_soil(hm, table, soil, wetness))


def climbs(
    grade_deg: float,
    table: SoilTable,
    soil: str,
    wetness: float,
    *,
    speed_mps: float = 3.0,
    duration_s: float = 20.0,
    min_progress: float = 0.2,
) -> bool:
    """Does the kinematic vehicle climb ``grade_deg`` on this soil (the module's rule)?"""
    b = KinematicBackend(soil_ramp(grade_deg, table, soil, wetness), 0.1)
    b.reset([START])
    st = None
    for _ in range(round(duration_s / b.dt_s)):
        st = b.step([(speed_mps, 0.0)])[0]
        if st.immobilised:
            return False
    assert st is not None
    progress = (st.position_m[0] - START[0]) / math.cos(math.radians(grade_deg))
    return progress >= min_progress * speed_mps * duration_s


def measured_gradeability(
    table: SoilTable, soil: str, wetness: float, tol_deg: float = 0.25, hi_deg: float = 40.0
) -> float:
    """The steepest ramp climbed, bisected to ``tol_deg``; 0 where the level is not climbed."""
    if not climbs(0.0, table, soil, wetness):
        return 0.0
    lo, hi = 0.0, hi_deg
    while hi - lo > tol_deg:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if climbs(mid, table, soil, wetness) else (lo, mid)
    return lo


def gradeability_rows(table: SoilTable | None = None) -> list[dict[str, Any]]:
    """One row per soil type and moisture state: RCI, the classes' limit, the measured value."""
    table = table or load_soil_table()
    rows = []
    for soil in table.types:
        for label, w in MOISTURE.items():
            traction = SoilTraction.of(soil_ramp(0.0, table, soil, w))
            assert traction is not None
            bogged = traction.bogged(0, 0)
            rows.append(
                {
                    "soil": soil,
                    "moisture": label,
                    "rci_psi": float(traction.rci[0, 0]),
                    "limit_deg": None if bogged else traction.gradeability_deg(0, 0),
                    "measured_deg": measured_gradeability(table, soil, w),
                }
            )
    return rows


def markdown(rows: list[dict[str, Any]]) -> str:
    """The rows as the Markdown table of ``docs/soil.md``."""
    out = [
        "| soil | moisture | RCI psi | classes' limit | measured | measured − limit |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        if r["limit_deg"] is None:
            limit, diff = "NO_GO (RCI < VCI1)", "bogged" if r["measured_deg"] == 0 else "?"
        else:
            limit, diff = f"{r['limit_deg']:.1f}°", f"{r['measured_deg'] - r['limit_deg']:+.1f}°"
        out.append(
            f"| {r['soil']} | {r['moisture']} | {r['rci_psi']:.0f} | {limit} | "
            f"{r['measured_deg']:.2f}° | {diff} |"
        )
    return "\n".join(out)


__all__ = [
    "climbs",
    "gradeability_rows",
    "markdown",
    "measured_gradeability",
    "soil_ramp",
    "uniform_soil",
]
