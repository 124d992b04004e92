"""The MuJoCo spawn probe of Experiment A: settle, hold still, then try to drive uphill."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mjtestbed.errors import PhysicsError
from mjtestbed.experiments.config import PhysicsCheckConfig
from mjtestbed.terrain.heightmap import Heightmap

_TICK_S = 0.1


def _rotation(quat_wxyz: tuple[float, float, float, float]) -> np.ndarray:
    """World-from-body rotation matrix ``(3, 3)`` of a unit quaternion (w, x, y, z)."""
    w, x, y, z = quat_wxyz
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def uphill_heading_rad(hm: Heightmap, x: float, y: float, h: float = 1.0) -> float:
    """Heading (ENU radians, counter-clockwise from +x) of steepest ascent at world ``(x, y)``."""
    x0, y0, x1, y1 = hm.extent_m
    xs = np.clip([x + h, x - h, x, x], x0, x1)
    ys = np.clip([y, y, y + h, y - h], y0, y1)
    e = hm.elevation_at(xs, ys)
    gx = (e[0] - e[1]) / max(xs[0] - xs[1], 1e-9)
    gy = (e[2] - e[3]) / max(ys[2] - ys[3], 1e-9)
    return math.atan2(gy, gx) if (gx or gy) else 0.0


def probe_spawn(
    hm: Heightmap, x: float, y: float, *, slope_max_deg: float, check: PhysicsCheckConfig
) -> dict[str, Any]:
    """Spawn one vehicle at ``(x, y)`` facing uphill and watch what the physics does.

    1. The world places the vehicle on the surface; it settles with the tracks braked.
    2. Hold: zero track command while settling and for ``check.hold_s``. More than
       ``check.slide_m`` of skid (ground motion the turning tracks do not explain) is a slide;
       slow creep with the tracks turning is not (the track servos are not brakes).
    3. Drive: forward at ``check.drive_speed_mps`` for ``check.drive_s`` along the steepest
       ascent. Less than ``check.climb_m`` of uphill progress is immobilised (the physics'
       own ``immobilised`` flag also counts).

    The vehicle's friction is μ = tan(slope_max_deg + traction margin) (the physics derives it
    from the NO_GO threshold, with the measured 2° margin that makes θ_max drivable), so a spawn
    well above θ_max fails and one the classes call traversable should not.

    Args:
        hm: the experiment map (world metres, row 0 north).
        x, y: spawn point, world metres.
        slope_max_deg: θ_max, the NO_GO slope the vehicle must traverse.
        check: probe settings.

    Returns:
        ``{"heading_rad", "hold_drift_m", "climb_m", "slid", "immobilised", "tipped",
        "failed", "error"}``; ``failed`` = slid or immobilised or tipped (or an error).
    """
    from mjtestbed.physics.config import PhysicsConfig, VehicleConfig
    from mjtestbed.physics.world import PhysicsWorld, Spawn

    heading = uphill_heading_rad(hm, x, y)
    patch = hm.window_around(x, y, check.patch_m)
    base = {
        "heading_rad": round(heading, 6),
        "hold_drift_m": None,
        "skid_m": None,
        "climb_m": None,
        "slid": False,
        "immobilised": False,
        "tipped": False,
        "error": None,
    }
    try:
        world = PhysicsWorld(
            patch,
            [Spawn(x, y, heading)],
            vehicle=VehicleConfig(slope_max_deg=slope_max_deg),
            config=PhysicsConfig(physics_cell_size_m=check.cell_size_m),
            settle=False,
        )
    except PhysicsError as exc:
        return {**base, "failed": True, "error": str(exc)}

    def pos() -> np.ndarray:
        return np.asarray(world.telemetry()[0].position_m[:2], np.float64)

    # Drift is measured from the placed pose (the hull origin need not sit exactly at the
    # spawn point), so settling counts: a vehicle that slides while settling has slid.
    start = pos()
    tipped = False
    skid = 0.0
    # Settle and hold with a zero track command. The tracks are velocity servos, not brakes,
    # so on any slope the vehicle creeps downhill with its tracks turning; that is not a slide.
    # A slide is ground motion the tracks do not explain: skid = ∫ |v_forward − v_track| dt.
    n_settle = round(world.config.settle_time_s / _TICK_S)
    world.set_twist(0, 0.0, 0.0)
    for _ in range(n_settle + round(check.hold_s / _TICK_S)):
        world.advance(_TICK_S)
        tel = world.telemetry()[0]
        rot = _rotation(tel.quat_wxyz)
        vel = np.asarray(tel.velocity_mps, np.float64)
        v_fwd = float(vel @ rot[:, 0])  # along the hull's x axis, on the slope
        v_side = float(vel @ rot[:, 1])
        v_track = 0.5 * (tel.track_speed_left_mps + tel.track_speed_right_mps)
        skid += math.hypot(v_fwd - v_track, v_side) * _TICK_S
        tipped |= bool(tel.tipped_over)
        if skid > check.slide_m or tipped:
            break  # it is sliding (or rolled); no point driving a vehicle that cannot stand
    drift = float(np.linalg.norm(pos() - start))
    slid = skid > check.slide_m
    out = {
        **base,
        "hold_drift_m": round(drift, 4),
        "skid_m": round(skid, 4),
        "slid": slid,
        "tipped": tipped,
    }
    if not (slid or tipped):
        p0 = pos()
        uphill = np.array([math.cos(heading), math.sin(heading)])
        world.set_twist(0, check.drive_speed_mps, 0.0)
        flag = False
        for _ in range(round(check.drive_s / _TICK_S)):
            world.advance(_TICK_S)
            tel = world.telemetry()[0]
            tipped |= bool(tel.tipped_over)
            flag |= bool(tel.immobilised)
        climb = float((pos() - p0) @ uphill)
        out.update(
            climb_m=round(climb, 4),
            immobilised=bool(flag or climb < check.climb_m),
            tipped=tipped,
        )
    out["failed"] = bool(out["slid"] or out["immobilised"] or out["tipped"])
    return out
