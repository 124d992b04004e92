"""Calibrate the kinematic twin on soft soil against MuJoCo: the soil mobility table.

On a level 80 m plane of uniform soil at each excess share ``s = (RCI - VCI1) / x_firm`` of
:data:`EXCESS_SHARES`, MuJoCo's vehicle and the uncalibrated twin drive straight at each
command of :data:`COMMANDS` (the steady speed over the last :data:`WINDOW_S` of
:data:`STRAIGHT_S`), and MuJoCo's turns at each (speed, yaw command) of :data:`TURN_SPEEDS` ×
:data:`YAW_COMMANDS` (the steady yaw rate over the last :data:`WINDOW_S` of :data:`TURN_S`);
the same runs without soil are the firm references. The factors are those of
:mod:`mjtestbed.physics.soil_mobility`. ``agreement`` then compares MuJoCo with the twin, with
and without the calibration, at states between the grid's::

    python -m mjtestbed.experiments.soil_twin                 # measure and print the agreement
    python -m mjtestbed.experiments.soil_twin --out models/tracked_vehicle/soil_mobility.toml
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from mjtestbed.kernel.backends import KinematicBackend
from mjtestbed.kernel.mujoco_backend import MujocoBackend
from mjtestbed.physics.climb import ramp_heightmap
from mjtestbed.physics.soil_mobility import SoilMobility, SoilMobilityTable, cached_soil_mobility
from mjtestbed.terrain.analysis import TerrainAnalysis, analyze
from mjtestbed.terrain.soil import analyze_soil, load_soil_table
from mjtestbed.terrain.soil.layer import SoilLayer
from mjtestbed.terrain.soil.nrmm import tracked_vehicle_figures
from mjtestbed.terrain.soil.traction import SoilTraction

EXCESS_SHARES = (0.02, 0.05, 0.1, 0.175, 0.25, 0.5, 0.75, 1.0)
COMMANDS = (1.5, 3.0, 5.0)
TURN_SPEEDS = (0.0, 1.5, 3.0)
YAW_COMMANDS = (0.4, 0.8)
PLANE_M = 80.0
CENTRE = (40.0, 40.0, 0.0)
STRAIGHT_S = 8.0
TURN_S = 6.0
WINDOW_S = 3.0
MIN_FIRM_YAW_RPS = 0.02
"""Below this firm-ground yaw rate (the skid-steer dead band) the yaw factor is 1."""
AGREEMENT_POINTS = ((0.07, 2.0, 1.5, 0.6), (0.4, 4.0, 2.0, 0.5), (0.6, 2.5, 0.0, 0.6))
"""``(share, straight command, turn speed, yaw command)`` between the grid's points."""


def excess_plane(share: float | None) -> TerrainAnalysis:
    """The level plane, of uniform soil at excess share ``share`` (None: no soil layer)."""
    hm = ramp_heightmap(0.0, length_m=PLANE_M, width_m=PLANE_M)
    base = analyze(hm)
    if share is None:
        return base
    table, vehicle = load_soil_table(), tracked_vehicle_figures()
    codes = np.full(hm.shape, table.types["CH"].code, np.uint8)
    wet = np.full(hm.shape, 1.0, np.float32)
    probe = analyze_soil(base, SoilLayer(codes, wet, np.zeros(hm.shape, np.float32), table,
                                         "temperate", "excess"))  # fmt: skip
    traction = SoilTraction.of(probe)
    assert traction is not None
    rci = np.full(hm.shape, vehicle.vci1 + share * traction.firm_excess, np.float32)
    return analyze_soil(base, SoilLayer(codes, wet, rci, table, "temperate", f"excess {share:g}"))


def _backend(analysis: TerrainAnalysis, physics: str, twin: SoilMobility | None):
    if physics == "mujoco":
        soil = analysis if analysis.soil is not None else None
        return MujocoBackend(analysis.heightmap, 0.1, soil=soil)
    return KinematicBackend(analysis, 0.1, soil_mobility=twin)


def _drive(analysis, physics, command, seconds, twin=None) -> list[Any]:
    b = _backend(analysis, physics, twin)
    b.reset([CENTRE])
    states = [b.step([command])[0] for _ in range(round(seconds / 0.1))]
    b.close()
    return states


def _yaw(q) -> float:
    w, x, y, z = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def steady_speed(analysis, physics, command_mps, twin=None) -> float:
    """Ground speed over the last :data:`WINDOW_S` of a straight drive, m/s."""
    st = _drive(analysis, physics, (command_mps, 0.0), STRAIGHT_S, twin)
    k = round(WINDOW_S / 0.1)
    a, b = st[-1 - k].position_m, st[-1].position_m
    return math.hypot(b[0] - a[0], b[1] - a[1]) / WINDOW_S


def steady_yaw_rate(analysis, physics, speed_mps, yaw_rps, twin=None) -> float:
    """Yaw rate over the last :data:`WINDOW_S` of a turn, rad/s."""
    st = _drive(analysis, physics, (speed_mps, yaw_rps), TURN_S, twin)
    k = round(WINDOW_S / 0.1)
    d = _yaw(st[-1].quat_wxyz) - _yaw(st[-1 - k].quat_wxyz)
    return ((d + math.pi) % (2.0 * math.pi) - math.pi) / WINDOW_S


def identity() -> SoilMobility:
    """A calibration whose factors are all 1 (the uncalibrated twin)."""
    return SoilMobility(
        SoilMobilityTable(
            excess_share=(0.0, 1.0),
            command_mps=(1.0,),
            turn_speed_mps=(0.0,),
            yaw_command_rps=(1.0,),
            speed_factor=((1.0,), (1.0,)),
            yaw_factor=(((1.0,),), ((1.0,),)),
        )
    )


def measure(progress=print) -> SoilMobilityTable:
    """Measure the table (about 70 drives, ~15 s)."""
    bare, flat = excess_plane(None), identity()
    firm_mj = {c: steady_speed(bare, "mujoco", c) for c in COMMANDS}
    firm_kin = {c: steady_speed(bare, "kinematic", c) for c in COMMANDS}
    firm_yaw = {
        (v, w): steady_yaw_rate(bare, "mujoco", v, w) for v in TURN_SPEEDS for w in YAW_COMMANDS
    }
    speed_rows, yaw_rows = [], []
    for share in EXCESS_SHARES:
        if share >= 1.0:
            speed_rows.append(tuple(1.0 for _ in COMMANDS))
            yaw_rows.append(tuple(tuple(1.0 for _ in YAW_COMMANDS) for _ in TURN_SPEEDS))
            continue
        plane = excess_plane(share)
        row = []
        for c in COMMANDS:
            mj = steady_speed(plane, "mujoco", c) / firm_mj[c]
            kin = steady_speed(plane, "kinematic", c, flat) / firm_kin[c]
            row.append(_clamp(mj / kin if kin > 0.0 else 1.0))
        speed_rows.append(tuple(row))
        turns = []
        for v in TURN_SPEEDS:
            cells = []
            for w in YAW_COMMANDS:
                ref = firm_yaw[(v, w)]
                got = steady_yaw_rate(plane, "mujoco", v, w)
                cells.append(_clamp(got / ref) if abs(ref) >= MIN_FIRM_YAW_RPS else 1.0)
            turns.append(tuple(cells))
        yaw_rows.append(tuple(turns))
        progress(f"excess share {share:g}: speed {row}, yaw {turns}")
    return SoilMobilityTable(
        generated_by="python -m mjtestbed.experiments.soil_twin --out FILE",
        excess_share=EXCESS_SHARES,
        command_mps=COMMANDS,
        turn_speed_mps=TURN_SPEEDS,
        yaw_command_rps=YAW_COMMANDS,
        speed_factor=tuple(speed_rows),
        yaw_factor=tuple(yaw_rows),
    )


def _clamp(v: float) -> float:
    return round(min(10.0, max(0.0, v)), 5)


def agreement(twin: SoilMobility | None = None) -> list[dict[str, Any]]:
    """MuJoCo against the twin, calibrated (``twin``, default the shipped table) and not, at
    :data:`AGREEMENT_POINTS`: each speed and yaw rate on the soil as a share of the same
    vehicle's on firm ground (the calibration is of the soil's effect; the firm twin's own error
    is the firm mobility table's, ``models/tracked_vehicle/mobility.md``)."""
    twin = twin or cached_soil_mobility()
    bare, flat = excess_plane(None), identity()
    rows = []
    for share, command, v, w in AGREEMENT_POINTS:
        plane = excess_plane(share)
        row: dict[str, Any] = {"excess_share": share, "command_mps": command, "turn": [v, w]}
        for name, physics, cal in (
            ("mujoco", "mujoco", None),
            ("twin", "kinematic", twin),
            ("uncalibrated", "kinematic", flat),
        ):
            firm_v = steady_speed(bare, physics, command, cal)
            firm_w = steady_yaw_rate(bare, physics, v, w, cal)
            row[f"speed_{name}"] = steady_speed(plane, physics, command, cal) / firm_v
            row[f"yaw_{name}"] = steady_yaw_rate(plane, physics, v, w, cal) / firm_w
        rows.append(row)
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, help="write the measured table here (TOML)")
    parser.add_argument("--json", action="store_true", help="print the agreement as JSON")
    args = parser.parse_args(argv)
    table = measure(progress=(lambda _m: None) if args.json else print)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(table.to_toml(), encoding="utf-8")
    rows = agreement(SoilMobility(table))
    if args.json:
        print(json.dumps({"table": table.model_dump(), "agreement": rows}))
        return
    print("on soil / on firm ground:")
    print("| share | command | speed MuJoCo | twin | uncalibrated | turn | yaw MuJoCo | twin | "
          "uncalibrated |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['excess_share']:g} | {r['command_mps']:g} | {r['speed_mujoco']:.3f} | "
            f"{r['speed_twin']:.3f} | {r['speed_uncalibrated']:.3f} | {r['turn'][0]:g}, "
            f"{r['turn'][1]:g} | {r['yaw_mujoco']:.3f} | {r['yaw_twin']:.3f} | "
            f"{r['yaw_uncalibrated']:.3f} |"
        )


if __name__ == "__main__":
    main()
