"""The kinematic vehicle's measured gradeability on each soil and moisture state, beside the
classes' limit ``min(atan(D/W), θ_max)``, and its fuel per km there (``docs/soil.md``, "The
vehicle on soil"). ``python -m mjtestbed.experiments.soil_gradeability [--soil ML,CL]
[--moisture 0.9,1] [--no-fuel]`` prints both tables (all of them: ~15 s) and exits 1 when a
measured value is below its limit or more than :data:`BAND_DEG` above it.

A climb is the rule of :func:`mjtestbed.physics.climb.climb` on the kinematic twin: a planar
ramp of uniform soil, the vehicle at rest facing up-slope and commanded ``speed_mps`` for
``duration_s``; it climbed when it advanced at least ``min_progress`` of the commanded distance
and was never immobilised. The gradeability is bisected to ``tol_deg``.
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import Any

import numpy as np

from mjtestbed.errors import ConfigError
from mjtestbed.kernel.backends import KinematicBackend
from mjtestbed.physics.climb import ramp_heightmap
from mjtestbed.terrain.analysis import TerrainAnalysis, analyze
from mjtestbed.terrain.heightmap import Heightmap
from mjtestbed.terrain.soil import SoilLayer, SoilTable, analyze_soil, load_soil_table
from mjtestbed.terrain.soil.layer import rci_of
from mjtestbed.terrain.soil.traction import SoilTraction

RAMP_M = 120.0
START = (20.0, 8.0, 0.0)
MOISTURE = (0.0, 0.5, 0.75, 0.9, 1.0)
"""The moisture states w of the published table (0 dry, 1 saturated)."""
BAND_DEG = 2.0
"""The goal: measured gradeability within this much above the classes' limit, never below."""


def moisture_label(w: float) -> str:
    """``dry``, ``saturated`` or ``w = 0.5``."""
    return {0.0: "dry", 1.0: "saturated"}.get(float(w), f"w = {w:g}")


def soil_layer(codes: np.ndarray, wetness: np.ndarray, table: SoilTable, source: str) -> SoilLayer:
    """A layer of given type codes and wetness per cell (the strength from the table)."""
    codes, wet = np.asarray(codes, np.uint8), np.asarray(wetness, np.float32)
    return SoilLayer(codes, wet, rci_of(codes, wet, table), table, "temperate", source)


def uniform_soil(hm: Heightmap, table: SoilTable, soil: str, wetness: float) -> SoilLayer:
    """A layer of one soil type at one moisture state on every cell of ``hm``."""
    codes = np.full(hm.shape, table.types[soil].code, np.uint8)
    return soil_layer(codes, np.full(hm.shape, wetness), table, "uniform")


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
    physics: str = "kinematic",
    min_progress: float = 0.2,
) -> bool:
    """Does the vehicle of ``physics`` climb ``grade_deg`` on this soil (the module's rule)?"""
    speed, duration = PHYSICS.get(physics, (1.0, 1.0))
    states = _drive(soil_ramp(grade_deg, table, soil, wetness), speed, duration, physics)
    st = states[-1]
    if st.immobilised:
        return False
    progress = (st.position_m[0] - START[0]) / math.cos(math.radians(grade_deg))
    return progress >= min_progress * speed * duration


PHYSICS = {"kinematic": (3.0, 20.0), "mujoco": (2.0, 8.0)}
"""The climb of each backend: ``(speed_mps, duration_s)`` (MuJoCo's is ``climb.climb``'s)."""


def _drive(analysis: TerrainAnalysis, speed_mps: float, duration_s: float, physics: str):
    """A vehicle of ``physics`` at rest at :data:`START` facing east, then driven straight: its
    states, one per 0.1 s tick, ending early when immobilised."""
    if physics == "mujoco":
        from mjtestbed.kernel.mujoco_backend import MujocoBackend

        soil = analysis if analysis.soil is not None else None
        b = MujocoBackend(analysis.heightmap, 0.1, soil=soil)
    elif physics == "kinematic":
        b = KinematicBackend(analysis, 0.1)
    else:
        raise ConfigError(f"physics={physics!r} is not one of {', '.join(PHYSICS)}")
    b.reset([START])
    states = []
    for _ in range(round(duration_s / b.dt_s)):
        states.append(b.step([(speed_mps, 0.0)])[0])
        if states[-1].immobilised:
            break
    b.close()
    return states


def burn_per_km(
    table: SoilTable | None,
    soil: str | None,
    wetness: float,
    *,
    grade_deg: float = 0.0,
    speed_mps: float = 3.0,
    duration_s: float = 30.0,
) -> float:
    """Fuel (% of the tank) per horizontal km by eq. 5 with the soil term, on a ramp of uniform
    soil (``soil=None``: no soil layer), the default episode's ``r_base`` and profile, no idle
    burn or leak; NaN where the vehicle does not move."""
    from mjtestbed.kernel.config import load_config
    from mjtestbed.logistics import consumption

    lc = load_config(None).logistics
    if soil is None:
        analysis = analyze(ramp_heightmap(grade_deg, length_m=RAMP_M))
    else:
        analysis = soil_ramp(grade_deg, table or load_soil_table(), soil, wetness)
    traction = SoilTraction.of(analysis)
    term = 0.0 if traction is None else float(traction.burn_term[0, 0])
    states = _drive(analysis, speed_mps, duration_s, "kinematic")
    fuel = math.fsum(
        consumption(lc.r_base, s.speed_mps, s.slope_deg, lc.profile, soil_term=term) for s in states
    )
    metres = states[-1].position_m[0] - START[0]
    return fuel / metres * 1000.0 if metres > 1.0 else math.nan


def measured_gradeability(
    table: SoilTable,
    soil: str,
    wetness: float,
    tol_deg: float = 0.25,
    hi_deg: float = 40.0,
    physics: str = "kinematic",
) -> float:
    """The steepest ramp climbed, bisected to ``tol_deg``; 0 where the level is not climbed."""
    if not climbs(0.0, table, soil, wetness, physics=physics):
        return 0.0
    lo, hi = 0.0, hi_deg
    while hi - lo > tol_deg:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if climbs(mid, table, soil, wetness, physics=physics) else (lo, mid)
    return lo


def gradeability_rows(
    table: SoilTable | None = None,
    soils: list[str] | None = None,
    moisture: tuple[float, ...] = MOISTURE,
    physics: str = "kinematic",
) -> list[dict[str, Any]]:
    """One row per soil type and moisture state: RCI, the classes' limit (None: bogged), the
    measured value and ``ok`` (within :data:`BAND_DEG` above the limit, or bogged and not
    moving).

    Raises:
        ConfigError: a soil the table does not have.
    """
    table = table or load_soil_table()
    for soil in soils or ():
        if soil not in table.types:
            raise ConfigError(f"soil={soil!r} is not one of {', '.join(table.types)}")
    rows = []
    for soil in soils or list(table.types):
        for w in moisture:
            traction = SoilTraction.of(soil_ramp(0.0, table, soil, w))
            assert traction is not None
            limit = None if traction.bogged(0, 0) else traction.gradeability_deg(0, 0)
            got = measured_gradeability(table, soil, w, physics=physics)
            ok = got == 0.0 if limit is None else 0.0 <= got - limit <= BAND_DEG
            rows.append(
                {
                    "soil": soil,
                    "moisture": moisture_label(w),
                    "rci_psi": float(traction.rci[0, 0]),
                    "limit_deg": limit,
                    "measured_deg": got,
                    "ok": ok,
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
            limit, diff = "NO_GO (RCI < VCI1)", "bogged" if r["ok"] else "moves!"
        else:
            limit, diff = f"{r['limit_deg']:.1f}°", f"{r['measured_deg'] - r['limit_deg']:+.1f}°"
        out.append(
            f"| {r['soil']} | {r['moisture']} | {r['rci_psi']:.0f} | {limit} | "
            f"{r['measured_deg']:.2f}° | {diff} |"
        )
    return "\n".join(out)


def fuel_markdown(soils: list[str], moisture: tuple[float, ...]) -> str:
    """Fuel per km (% of the tank) on each soil and moisture state, level and 10°."""
    table = load_soil_table()
    base = {g: burn_per_km(None, None, 0.0, grade_deg=g) for g in (0.0, 10.0)}
    out = [
        "| soil | moisture | level %/km | × no soil | 10° %/km | × no soil |",
        "|---|---|---|---|---|---|",
        f"| no soil | | {base[0.0]:.0f} | 1.00 | {base[10.0]:.0f} | 1.00 |",
    ]
    for soil in soils:
        for w in moisture:
            cells = []
            for g in (0.0, 10.0):
                f = burn_per_km(table, soil, w, grade_deg=g)
                cells += ["stalls", "–"] if math.isnan(f) else [f"{f:.0f}", f"{f / base[g]:.2f}"]
            out.append(f"| {soil} | {moisture_label(w)} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    """Print the tables; 1 when a measured value is outside the band."""
    p = argparse.ArgumentParser(
        prog="python -m mjtestbed.experiments.soil_gradeability",
        description="The kinematic vehicle's gradeability and fuel per km on each soil.",
    )
    p.add_argument("--soil", help="comma-separated soil types (default: all of the table)")
    p.add_argument("--moisture", help="comma-separated moisture states w in [0, 1]")
    p.add_argument("--no-fuel", action="store_true", help="skip the fuel table")
    p.add_argument("--physics", default="kinematic", help="kinematic (default) or mujoco")
    a = p.parse_args(argv)
    soils = a.soil.split(",") if a.soil else list(load_soil_table().types)
    try:
        moisture = tuple(float(w) for w in a.moisture.split(",")) if a.moisture else MOISTURE
    except ValueError:
        moisture = (math.nan,)
    try:
        if not all(0.0 <= w <= 1.0 for w in moisture):
            raise ConfigError(f"--moisture {a.moisture!r} must be numbers in [0, 1]")
        rows = gradeability_rows(soils=soils, moisture=moisture, physics=a.physics)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(markdown(rows))
    if not a.no_fuel:
        print()
        print(fuel_markdown(soils, moisture))
    return 0 if all(r["ok"] for r in rows) else 1


__all__ = [
    "burn_per_km",
    "climbs",
    "fuel_markdown",
    "gradeability_rows",
    "main",
    "markdown",
    "measured_gradeability",
    "moisture_label",
    "soil_ramp",
    "uniform_soil",
]


if __name__ == "__main__":
    sys.exit(main())
