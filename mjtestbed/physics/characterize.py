"""Characterise the tracked vehicle on tilted planes: its mobility limits by heading.

A *characterisation plane* is a flat heightmap tilted at ``slope_deg`` that rises to the east
(+x). A *heading relative to the fall line* is ``0°`` straight up the slope, ``90°`` across it
(the slope rising on the vehicle's right), ``180°`` straight down. On a plane the terrain
analysis' slope is exact, so what the vehicle does there is the physics' answer to "can it
drive on a θ° cell at this heading?", free of discretisation.

The same planes feed the twin calibration (the kinematic model's mobility table): call
:func:`drive_on_plane` over a grid of slopes and headings, or :func:`mobility_table`.

Measured quantities:

* **drive** (:func:`drive_on_plane`): spawn at rest, settle braked, then follow a straight line
  at the heading with a heading-holding yaw controller (what a route follower does) at a
  commanded speed. Progress along the line, down-slope drift off it, speed, slip, pitch and
  roll; a *stop* is too little progress, classified by cause.
* **hold** (:func:`hold_on_plane`): settle and hold a zero command; the skid (ground motion the
  tracks do not explain) says whether the vehicle stands or slides.
* **limits** (:func:`gradeability_at`, :func:`side_slope_limit`, :func:`rollover_angle`):
  bisections of the steepest plane on which a drive (or a hold) succeeds.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from mjtestbed.errors import PhysicsError
from mjtestbed.physics.climb import ramp_heightmap
from mjtestbed.physics.config import PhysicsConfig, VehicleConfig
from mjtestbed.terrain.heightmap import Heightmap

PLANE_SIZE_M = 72.0
"""Side of the square characterisation plane, metres: room for a 10 s drive at 3 m/s at any
heading from the centre, with the hull's half-diagonal to spare."""
PLANE_CELL_M = 1.0
"""A plane is exact at any cell size; coarse cells keep the coplanar contacts few (fast)."""
TICK_S = 0.1
"""Control period of the characterisation drives (the kernel's default 10 Hz)."""

CAUSES = ("traction", "side_slip", "hull_contact", "rollover")
"""Why a vehicle stops, in the order they are tested: rollover beats hull contact beats side
slip beats traction."""


def plane_heightmap(
    slope_deg: float, size_m: float = PLANE_SIZE_M, cell_size_m: float = PLANE_CELL_M
) -> Heightmap:
    """A square plane rising to the east at ``slope_deg`` degrees (row 0 north, origin (0, 0)).

    Raises:
        PhysicsError: for a slope outside [0, 80) degrees.
    """
    return ramp_heightmap(slope_deg, length_m=size_m, width_m=size_m, cell_size_m=cell_size_m)


def _wrap(a: float) -> float:
    """Angle wrapped to (-π, π]."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class PlaneRun:
    """One drive (or hold) on a characterisation plane.

    Attributes:
        slope_deg: plane slope, degrees.
        heading_deg: commanded heading relative to the fall line (0 up, 90 across, 180 down).
        command_mps: commanded forward speed, m/s (0 for a hold).
        duration_s: simulated drive time, s.
        progress_m: hull displacement along the commanded line, metres (positive forward).
        drift_m: displacement across the line, positive down-slope, metres.
        mean_speed_mps: progress over the last half of the run divided by its duration, m/s.
        max_speed_mps: largest hull ground speed seen, m/s.
        mean_slip: mean of both tracks' slip magnitudes.
        max_heading_error_deg: largest deviation of the hull heading from the commanded one.
        max_pitch_deg: largest absolute hull pitch, degrees.
        max_roll_deg: largest absolute hull roll, degrees.
        hull_contacts: ticks with the hull touching the ground.
        tipped: the hull tilted past the vehicle's ``tip_over_deg``.
        immobilised: the vehicle's own immobilisation flag was raised.
        skid_m: for a hold, ground motion the tracks do not explain, metres.
        stopped: the run failed (see :func:`drive_on_plane` / :func:`hold_on_plane`).
        cause: one of :data:`CAUSES` when stopped, else None.
    """

    slope_deg: float
    heading_deg: float
    command_mps: float
    duration_s: float
    progress_m: float
    drift_m: float
    mean_speed_mps: float
    max_speed_mps: float
    mean_slip: float
    max_heading_error_deg: float
    max_pitch_deg: float
    max_roll_deg: float
    hull_contacts: int
    tipped: bool
    immobilised: bool
    skid_m: float
    stopped: bool
    cause: str | None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return asdict(self)


def _world(slope_deg: float, heading_deg: float, travel_m: float, vehicle, config):
    from mjtestbed.physics.world import PhysicsWorld, Spawn

    hm = plane_heightmap(slope_deg)
    x0, y0, x1, y1 = hm.extent_m
    half = PLANE_SIZE_M / 2.0
    centre = np.array([0.5 * (x0 + x1), 0.5 * (y0 + y1)])
    # World heading of the line: the fall line points up-slope along +x; heading_deg turns
    # clockwise (towards -y), so 90° has the slope rising on the vehicle's right.
    psi = -math.radians(heading_deg)
    u = np.array([math.cos(psi), math.sin(psi)])
    reach = half - 4.0
    if travel_m > 2.0 * reach:
        raise PhysicsError(
            f"a {travel_m:.1f} m drive does not fit the {PLANE_SIZE_M:.0f} m characterisation "
            f"plane; shorten duration_s or speed_mps"
        )
    start = centre - u * min(travel_m / 2.0, reach)
    world = PhysicsWorld(
        hm, [Spawn(float(start[0]), float(start[1]), psi)], vehicle=vehicle, config=config
    )
    return world, psi, u


def _downslope_across(u: np.ndarray) -> np.ndarray:
    """The unit vector across the line ``u`` that points down the plane (which falls towards
    -x); either one for the fall line."""
    n = np.array([-u[1], u[0]])
    return -n if float(n @ np.array([-1.0, 0.0])) < 0.0 else n


def _follow_line(
    world,
    p0: np.ndarray,
    u: np.ndarray,
    speed_mps: float,
    lookahead_m: float,
    heading_gain: float,
    max_yaw_rate_rps: float,
):
    """One tick of the line follower; the telemetry after it.

    Pure pursuit on the line ``p0 + s u``: aim at the point ``lookahead_m`` ahead of the hull's
    projection on it, yaw rate ``heading_gain`` x heading error within ``max_yaw_rate_rps``.
    """
    t = world.telemetry()[0]
    rel = np.asarray(t.position_m[:2], np.float64) - p0
    aim = p0 + u * (float(rel @ u) + lookahead_m) - np.asarray(t.position_m[:2])
    err = _wrap(math.atan2(aim[1], aim[0]) - t.heading_rad)
    w = max(-max_yaw_rate_rps, min(max_yaw_rate_rps, heading_gain * err))
    world.set_twist(0, speed_mps, w)
    world.advance(TICK_S)
    return world.telemetry()[0]


def _classify(
    stopped: bool, tipped: bool, hull_ticks: int, drift_m: float, side_slip_m: float
) -> str | None:
    if not stopped:
        return None
    if tipped:
        return "rollover"
    if hull_ticks:
        return "hull_contact"
    if drift_m > side_slip_m:
        return "side_slip"
    return "traction"


def drive_on_plane(
    slope_deg: float,
    heading_deg: float,
    *,
    vehicle: VehicleConfig | None = None,
    config: PhysicsConfig | None = None,
    speed_mps: float = 3.0,
    duration_s: float = 10.0,
    min_progress: float = 0.25,
    side_slip_m: float = 2.0,
    heading_gain: float = 2.0,
    max_yaw_rate_rps: float = 0.8,
    lookahead_m: float = 6.0,
) -> PlaneRun:
    """Drive a straight line at ``heading_deg`` from the fall line on a ``slope_deg`` plane.

    A line follower keeps the hull on the line, as a route follower does: it aims at the point
    ``lookahead_m`` ahead on the line (pure pursuit) with yaw rate ``heading_gain`` x heading
    error, clipped to ``max_yaw_rate_rps``; on a side slope it crabs up-slope to hold the line.
    The run *stops* when the vehicle tips over, is immobilised, advances less than
    ``min_progress`` x ``speed_mps`` x ``duration_s`` along the line, or drifts more than
    ``side_slip_m`` down-slope off it (it cannot hold the line).

    Raises:
        PhysicsError: for a bad slope, or a drive longer than the plane.
    """
    vehicle = vehicle or VehicleConfig()
    config = config or PhysicsConfig()
    travel = abs(speed_mps) * duration_s
    world, psi, u = _world(slope_deg, heading_deg, travel, vehicle, config)
    n = _downslope_across(u)
    p0 = np.asarray(world.telemetry()[0].position_m[:2], np.float64)
    n_ticks = round(duration_s / TICK_S)
    slips, speeds, herr, pitch, roll = [], [], [], [], []
    hull_ticks, tipped, immob = 0, False, False
    half_progress = None
    for k in range(n_ticks):
        t = _follow_line(world, p0, u, speed_mps, lookahead_m, heading_gain, max_yaw_rate_rps)
        xy = np.asarray(t.position_m[:2], np.float64)
        slips.append(0.5 * (abs(t.slip_left) + abs(t.slip_right)))
        speeds.append(math.hypot(t.velocity_mps[0], t.velocity_mps[1]))
        herr.append(abs(math.degrees(_wrap(psi - t.heading_rad))))
        pitch.append(abs(t.pitch_deg))
        roll.append(abs(t.roll_deg))
        hull_ticks += int(t.hull_collision_count > 0)
        tipped |= bool(t.tipped_over)
        immob |= bool(t.immobilised)
        if k + 1 == n_ticks // 2:
            half_progress = float((xy - p0) @ u)
        if tipped:
            break
    xy = np.asarray(world.telemetry()[0].position_m[:2], np.float64)
    progress = float((xy - p0) @ u)
    drift = float((xy - p0) @ n) if heading_deg % 180.0 else 0.0
    elapsed = world.time_s
    second_half = progress - (half_progress if half_progress is not None else 0.0)
    mean_speed = second_half / max(elapsed - 0.5 * duration_s, TICK_S)
    stopped = bool(
        tipped
        or immob
        or progress < min_progress * abs(speed_mps) * duration_s
        or drift > side_slip_m
    )
    return PlaneRun(
        slope_deg=float(slope_deg),
        heading_deg=float(heading_deg),
        command_mps=float(speed_mps),
        duration_s=round(elapsed, 6),
        progress_m=round(progress, 4),
        drift_m=round(drift, 4),
        mean_speed_mps=round(mean_speed, 4),
        max_speed_mps=round(max(speeds), 4),
        mean_slip=round(float(np.mean(slips)), 4),
        max_heading_error_deg=round(max(herr), 3),
        max_pitch_deg=round(max(pitch), 3),
        max_roll_deg=round(max(roll), 3),
        hull_contacts=hull_ticks,
        tipped=tipped,
        immobilised=immob,
        skid_m=0.0,
        stopped=stopped,
        cause=_classify(stopped, tipped, hull_ticks, drift, side_slip_m),
    )


def hold_on_plane(
    slope_deg: float,
    heading_deg: float,
    *,
    vehicle: VehicleConfig | None = None,
    config: PhysicsConfig | None = None,
    hold_s: float = 3.0,
    slide_m: float = 0.5,
) -> PlaneRun:
    """Settle on a ``slope_deg`` plane at ``heading_deg`` and hold a zero track command.

    The tracks are velocity servos, not brakes, so a vehicle creeps with its tracks turning;
    a *slide* is ground motion the tracks do not explain, integrated as
    ``skid = ∫ |v_ground − v_track| dt``. The hold stops (fails) when the skid exceeds
    ``slide_m`` or the vehicle rolls over.
    """
    vehicle = vehicle or VehicleConfig()
    config = config or PhysicsConfig()
    world, _, u = _world(slope_deg, heading_deg, 0.0, vehicle, config)
    p0 = np.asarray(world.telemetry()[0].position_m[:2], np.float64)
    skid, roll, pitch, tipped, hull = 0.0, [], [], False, 0
    for _ in range(round(hold_s / TICK_S)):
        world.set_tracks(0, 0.0, 0.0)
        world.advance(TICK_S)
        t = world.telemetry()[0]
        h = t.heading_rad
        fwd = np.array([math.cos(h), math.sin(h)])
        vel = np.asarray(t.velocity_mps[:2], np.float64)
        v_track = 0.5 * (t.track_speed_left_mps + t.track_speed_right_mps)
        skid += float(np.linalg.norm(vel - v_track * fwd)) * TICK_S
        roll.append(abs(t.roll_deg))
        pitch.append(abs(t.pitch_deg))
        tipped |= bool(t.tipped_over)
        hull += int(t.hull_collision_count > 0)
    xy = np.asarray(world.telemetry()[0].position_m[:2], np.float64)
    stopped = bool(tipped or skid > slide_m)
    d = xy - p0
    return PlaneRun(
        slope_deg=float(slope_deg),
        heading_deg=float(heading_deg),
        command_mps=0.0,
        duration_s=round(world.time_s, 6),
        progress_m=round(float(d @ u), 4),
        drift_m=round(float(-d[0]), 4),
        mean_speed_mps=0.0,
        max_speed_mps=0.0,
        mean_slip=0.0,
        max_heading_error_deg=0.0,
        max_pitch_deg=round(max(pitch), 3),
        max_roll_deg=round(max(roll), 3),
        hull_contacts=hull,
        tipped=tipped,
        immobilised=False,
        skid_m=round(skid, 4),
        stopped=stopped,
        cause=("rollover" if tipped else "side_slip") if stopped else None,
    )


def _bisect(ok, lo: float, hi: float, tol: float) -> float | None:
    """Largest slope in [lo, hi] where ``ok`` holds (within ``tol``); None if ``lo`` fails."""
    if not ok(lo):
        return None
    if ok(hi):
        return hi
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if ok(mid):
            lo = mid
        else:
            hi = mid
    return round(lo, 3)


def drive_limit(
    heading_deg: float,
    *,
    vehicle: VehicleConfig | None = None,
    config: PhysicsConfig | None = None,
    lo_deg: float = 5.0,
    hi_deg: float = 45.0,
    tol_deg: float = 0.25,
    **drive_kwargs: Any,
) -> float | None:
    """Steepest plane driven at ``heading_deg`` from the fall line without a stop, degrees.

    Returns ``hi_deg`` when even that is driven (downhill, for instance), None when ``lo_deg``
    already stops.
    """

    def ok(s: float) -> bool:
        return not drive_on_plane(
            s, heading_deg, vehicle=vehicle, config=config, **drive_kwargs
        ).stopped

    return _bisect(ok, lo_deg, hi_deg, tol_deg)


def hold_limit(
    heading_deg: float,
    *,
    vehicle: VehicleConfig | None = None,
    config: PhysicsConfig | None = None,
    lo_deg: float = 5.0,
    hi_deg: float = 70.0,
    tol_deg: float = 0.25,
) -> float | None:
    """Steepest plane the braked vehicle holds at ``heading_deg`` without sliding or rolling."""

    def ok(s: float) -> bool:
        return not hold_on_plane(s, heading_deg, vehicle=vehicle, config=config).stopped

    return _bisect(ok, lo_deg, hi_deg, tol_deg)


def rollover_angle(
    *,
    vehicle: VehicleConfig | None = None,
    config: PhysicsConfig | None = None,
    tol_deg: float = 0.5,
) -> float | None:
    """Side slope (heading 90°) at which the braked vehicle rolls over, on ground with enough
    friction that it cannot slide first (μ = tan 80°); the vehicle's mass and geometry as
    ``vehicle``. None when it does not roll below 75°."""
    vehicle = vehicle or VehicleConfig()
    sticky = vehicle.model_copy(
        update={"traction_margin_deg": min(15.0, 80.0 - vehicle.slope_max_deg)}
    )
    sticky = sticky.model_copy(update={"slope_max_deg": 80.0 - sticky.traction_margin_deg})

    def rolls(s: float) -> bool:
        return hold_on_plane(s, 90.0, vehicle=sticky, config=config).tipped

    lo, hi = 30.0, 75.0
    if not rolls(hi):
        return None
    while hi - lo > tol_deg:
        mid = 0.5 * (lo + hi)
        if rolls(mid):
            hi = mid
        else:
            lo = mid
    return round(hi, 3)


HEADINGS_DEG = (0.0, 30.0, 45.0, 60.0, 90.0, 120.0, 135.0, 150.0, 180.0)
"""Headings from the fall line of the characterisation table, degrees."""


def mobility_table(
    slopes_deg: tuple[float, ...],
    headings_deg: tuple[float, ...] = HEADINGS_DEG,
    *,
    vehicle: VehicleConfig | None = None,
    config: PhysicsConfig | None = None,
    **drive_kwargs: Any,
) -> list[dict[str, Any]]:
    """:func:`drive_on_plane` on every (slope, heading): the grid the twin calibration reads."""
    return [
        drive_on_plane(s, h, vehicle=vehicle, config=config, **drive_kwargs).to_dict()
        for s in slopes_deg
        for h in headings_deg
    ]


def characterize(
    *,
    vehicle: VehicleConfig | None = None,
    config: PhysicsConfig | None = None,
    headings_deg: tuple[float, ...] = HEADINGS_DEG,
    tol_deg: float = 0.25,
    speed_mps: float = 3.0,
) -> dict[str, Any]:
    """The vehicle's limits by heading from the fall line (the README's table).

    Returns:
        ``{"slope_max_deg", "friction", "friction_angle_deg", "speed_mps", "drive_limit_deg":
        {heading: deg}, "hold_limit_deg": {heading: deg}, "all_headings_limit_deg",
        "rollover_deg", "downhill": {...}}`` where ``all_headings_limit_deg`` is the
        smallest drive limit over the headings (the steepest slope a route may take at any
        heading) and ``downhill`` is the drive at θ_max straight down (speed held?).
    """
    vehicle = vehicle or VehicleConfig()
    drive = {
        f"{h:g}": drive_limit(
            h, vehicle=vehicle, config=config, tol_deg=tol_deg, speed_mps=speed_mps
        )
        for h in headings_deg
    }
    hold = {
        f"{h:g}": hold_limit(h, vehicle=vehicle, config=config, tol_deg=tol_deg)
        for h in (0.0, 45.0, 90.0, 180.0)
    }
    known = [v for v in drive.values() if v is not None]
    down = drive_on_plane(
        vehicle.slope_max_deg, 180.0, vehicle=vehicle, config=config, speed_mps=speed_mps
    )
    return {
        "slope_max_deg": vehicle.slope_max_deg,
        "friction": round(vehicle.friction, 6),
        "friction_angle_deg": vehicle.friction_angle_deg,
        "speed_mps": speed_mps,
        "drive_limit_deg": drive,
        "hold_limit_deg": hold,
        "all_headings_limit_deg": min(known) if len(known) == len(drive) else None,
        "rollover_deg": rollover_angle(vehicle=vehicle, config=config),
        "downhill_at_slope_max": {
            "command_mps": speed_mps,
            "max_speed_mps": down.max_speed_mps,
            "mean_speed_mps": down.mean_speed_mps,
            "stopped": down.stopped,
        },
    }


def ground_under_tracks(
    hm: Heightmap,
    points_xy: np.ndarray,
    headings_rad: np.ndarray,
    *,
    vehicle: VehicleConfig | None = None,
    cell_size_m: float | None = 0.4,
    patch_m: float = 24.0,
    footprint_radius_m: float = 2.45,
    footprint_method: str = "plane",
) -> list[dict[str, Any]]:
    """Settle the vehicle at each point of a rough map and compare what it stands on.

    For each point: the slope of the plane through the ten settled road-wheel centres (the
    slope the tracks actually stand on), the hull's tilt (larger on a slope: the downhill
    springs compress), the paper's point slope of the centre cell, and the footprint slope of
    :func:`mjtestbed.terrain.mobility.footprint_slope_deg` (``footprint_method``) there.

    Args:
        hm: the map (world metres).
        points_xy: ``(n, 2)`` world points at least ``patch_m / 2`` inside the map.
        headings_rad: ``(n,)`` hull headings (ENU, counter-clockwise from east).
        vehicle: the vehicle config.
        cell_size_m: physics heightfield cell size, metres (None: the map's).
        patch_m: side of the square patch of map simulated around each point, metres.
        footprint_radius_m: disk radius of the footprint slope, metres.
        footprint_method: ``"plane"`` or ``"max"``.

    Returns:
        One ``{"x_m", "y_m", "heading_rad", "point_slope_deg", "footprint_slope_deg",
        "track_slope_deg", "tilt_deg"}`` per point (the last two None where the spawn was
        refused).
    """
    from mjtestbed.physics.world import PhysicsWorld, Spawn
    from mjtestbed.terrain.analysis import slope_deg
    from mjtestbed.terrain.mobility import footprint_slope_deg

    vehicle = vehicle or VehicleConfig()
    config = PhysicsConfig(physics_cell_size_m=cell_size_m)
    point = slope_deg(hm)
    fp = footprint_slope_deg(hm, footprint_radius_m, footprint_method)  # type: ignore[arg-type]
    rows, cols = hm.shape
    out = []
    for (x, y), h in zip(np.asarray(points_xy, np.float64), headings_rad, strict=True):
        r, c = hm.xy_to_rc(x, y)
        r = int(np.clip(np.rint(r), 0, rows - 1))
        c = int(np.clip(np.rint(c), 0, cols - 1))
        rec = {
            "x_m": round(float(x), 3),
            "y_m": round(float(y), 3),
            "heading_rad": round(float(h), 5),
            "point_slope_deg": round(float(point[r, c]), 3),
            "footprint_slope_deg": round(float(fp[r, c]), 3),
            "track_slope_deg": None,
            "tilt_deg": None,
        }
        try:
            world = PhysicsWorld(
                hm.window_around(float(x), float(y), patch_m),
                [Spawn(float(x), float(y), float(h))],
                vehicle=vehicle,
                config=config,
            )
        except PhysicsError:
            out.append(rec)
            continue
        v = world.vehicle(0)
        wheels = world.data.xpos[v.road_wheel_body_ids]
        a = np.column_stack([np.ones(len(wheels)), wheels[:, 0], wheels[:, 1]])
        _, bx, by = np.linalg.lstsq(a, wheels[:, 2], rcond=None)[0]
        rec["track_slope_deg"] = round(math.degrees(math.atan(math.hypot(bx, by))), 3)
        rec["tilt_deg"] = round(v.tilt_deg(), 3)
        out.append(rec)
    return out


# ---------------------------------------------------------------------------------------------
# The mobility table (issue 14): the kinematic twin's calibration grid
# ---------------------------------------------------------------------------------------------

TABLE_GRADES_DEG = (-32.0, -25.0, -20.0, -15.0, -10.0, -5.0, 0.0, 5.0, 10.0, 15.0, 20.0, 25.0)
TABLE_GRADES_DEG += (29.0, 31.0, 33.0)
"""Grades along the heading of the shipped table, degrees (up > 0): 0 to past gradeability."""
TABLE_SIDES_DEG = (0.0, 10.0, 20.0, 25.0, 28.0, 30.0)
"""Side slopes of the shipped table, degrees."""
TABLE_COMMANDS_MPS = (1.5, 3.0, 5.0)
"""Commanded speeds of the shipped table, m/s (the supply run cruises at 5)."""
TABLE_DURATION_S = 8.0
"""Drive time of one table cell, s (the steady figures are read from its second half)."""


def plane_for(grade_deg: float, side_deg: float) -> tuple[float, float]:
    """``(slope_deg, heading_deg)`` of the plane and heading from the fall line on which a
    vehicle meets ``grade_deg`` along its heading and ``side_deg`` across it."""
    tg, ts = math.tan(math.radians(grade_deg)), math.tan(math.radians(abs(side_deg)))
    slope = math.degrees(math.atan(math.hypot(tg, ts)))
    heading = math.degrees(math.atan2(ts, tg)) if slope > 0.0 else 0.0
    return slope, heading


def measure_cell(
    grade_deg: float,
    side_deg: float,
    command_mps: float,
    *,
    vehicle: VehicleConfig | None = None,
    config: PhysicsConfig | None = None,
    duration_s: float = TABLE_DURATION_S,
    r_base: float = 0.09,
    profile: str = "tracked_diesel",
    min_progress: float = 0.25,
    side_slip_m: float = 2.0,
    heading_gain: float = 2.0,
    max_yaw_rate_rps: float = 0.8,
    lookahead_m: float = 6.0,
) -> dict[str, Any]:
    """Drive one cell of the mobility table and measure its fields.

    The drive is :func:`drive_on_plane`'s (same line follower, same stop rule) on the plane of
    :func:`plane_for`; the steady figures come from the second half of the drive.

    Returns:
        ``{"grade_deg", "side_slope_deg", "command_mps", "slope_deg", "heading_deg"}`` and the
        table fields of :mod:`mjtestbed.physics.mobility` (``speed_ratio``, ``stopped``,
        ``drift_mps``, ``slip``, ``speed_reading_ratio``, ``fuel_per_m_pct``,
        ``rise_time_s``), plus ``immobilised`` and ``cause``.
    """
    from mjtestbed.logistics.energy import consumption

    vehicle = vehicle or VehicleConfig()
    config = config or PhysicsConfig()
    slope, heading = plane_for(grade_deg, side_deg)
    travel = abs(command_mps) * duration_s
    world, _, u = _world(slope, heading, travel, vehicle, config)
    n = _downslope_across(u)
    p0 = np.asarray(world.telemetry()[0].position_m[:2], np.float64)
    n_ticks = round(duration_s / TICK_S)
    half = n_ticks // 2
    prev = p0.copy()
    along, path, fuel, reading, slips = [], [], 0.0, [], []
    tipped = immob = False
    hull_ticks = 0
    xy_half = p0
    for k in range(n_ticks):
        t = _follow_line(world, p0, u, command_mps, lookahead_m, heading_gain, max_yaw_rate_rps)
        xy = np.asarray(t.position_m[:2], np.float64)
        step = xy - prev
        prev = xy
        along.append(float(step @ u) / TICK_S)
        tipped |= bool(t.tipped_over)
        immob |= bool(t.immobilised)
        hull_ticks += int(t.hull_collision_count > 0)
        if k + 1 == half:
            xy_half = xy
        if k + 1 > half:
            path.append(float(np.hypot(*step)))
            reading.append(float(t.speed_mps))
            slips.append(0.5 * (abs(t.slip_left) + abs(t.slip_right)))
            fuel += consumption(r_base, float(t.speed_mps), float(t.slope_deg), profile)
        if tipped:
            break
    xy = prev
    progress = float((xy - p0) @ u)
    drift = float((xy - p0) @ n) if heading % 180.0 else 0.0
    t_half = max((len(along) - half) * TICK_S, TICK_S)
    steady = float((xy - xy_half) @ u) / t_half
    drift_rate = max(0.0, float((xy - xy_half) @ n) / t_half) if heading % 180.0 else 0.0
    stopped = bool(
        tipped or immob or progress < min_progress * abs(command_mps) * duration_s or drift > 2.0
    )
    ground = sum(path) / t_half
    moving = ground > 0.05 and not stopped
    rise = duration_s
    if steady > 0.05:
        for k, v in enumerate(along):
            if v >= 0.9 * steady:
                rise = (k + 1) * TICK_S
                break
    return {
        "grade_deg": float(grade_deg),
        "side_slope_deg": float(side_deg),
        "command_mps": float(command_mps),
        "slope_deg": round(slope, 4),
        "heading_deg": round(heading, 4),
        "speed_ratio": round(steady / command_mps, 5),
        "stopped": stopped,
        "drift_mps": round(drift_rate, 5),
        "slip": round(float(np.mean(slips)) if slips else 1.0, 5),
        "speed_reading_ratio": round(float(np.mean(reading)) / ground, 5) if moving else 1.0,
        "fuel_per_m_pct": round(fuel / sum(path), 6) if moving else math.nan,
        "rise_time_s": round(rise, 3),
        "immobilised": immob,
        "cause": _classify(stopped, tipped, hull_ticks, drift, side_slip_m),
    }


TURN_SPEEDS_MPS = (0.0, 1.5, 3.0, 5.0)
"""Forward speeds of the turning table, m/s (0: turning on the spot)."""
TURN_YAW_RPS = (0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 0.6, 0.8)
"""Commanded yaw rates of the turning table, rad/s (skid steering has a dead band: fine steps
at the low end)."""
TURN_DURATION_S = 4.0
"""Drive time of one turning cell, s (steady yaw rate read from its second half)."""


def measure_turn(
    speed_mps: float,
    yaw_rate_rps: float,
    *,
    vehicle: VehicleConfig | None = None,
    config: PhysicsConfig | None = None,
    duration_s: float = TURN_DURATION_S,
) -> dict[str, Any]:
    """Command a constant twist on flat ground; measure the yaw rate the hull achieves.

    Skid steering turns by track-speed difference against the ground's lateral friction, so
    the hull turns slower than commanded, and hardly at all below a dead band.

    Returns:
        ``{"speed_mps", "yaw_command_rps", "yaw_rate_ratio", "yaw_rise_time_s"}``: the steady
        yaw rate (second half) over the command, and the time to 90 % of it.
    """
    from mjtestbed.physics.world import PhysicsWorld, Spawn

    vehicle = vehicle or VehicleConfig()
    config = config or PhysicsConfig()
    hm = plane_heightmap(0.0)
    world = PhysicsWorld(
        hm, [Spawn(PLANE_SIZE_M / 2, PLANE_SIZE_M / 2, 0.0)], vehicle=vehicle, config=config
    )
    yaws = [world.telemetry()[0].heading_rad]
    n = round(duration_s / TICK_S)
    for _ in range(n):
        world.set_twist(0, speed_mps, yaw_rate_rps)
        world.advance(TICK_S)
        yaws.append(world.telemetry()[0].heading_rad)
    y = np.unwrap(np.asarray(yaws))
    half = n // 2
    steady = float(y[-1] - y[half]) / ((n - half) * TICK_S)
    rates = np.diff(y) / TICK_S
    rise = duration_s
    if abs(steady) > 1e-3:
        hit = np.nonzero(rates * np.sign(steady) >= 0.9 * abs(steady))[0]
        if hit.size:
            rise = float(hit[0] + 1) * TICK_S
    return {
        "speed_mps": float(speed_mps),
        "yaw_command_rps": float(yaw_rate_rps),
        "yaw_rate_ratio": round(max(0.0, steady / yaw_rate_rps), 5),
        "yaw_rise_time_s": round(rise, 3),
    }


def _turn_task(args: tuple) -> dict[str, Any]:
    v, w, vehicle, config = args
    return measure_turn(v, w, vehicle=vehicle, config=config)


def measure_turning(
    speeds_mps: tuple[float, ...] = TURN_SPEEDS_MPS,
    yaw_rates_rps: tuple[float, ...] = TURN_YAW_RPS,
    *,
    vehicle: VehicleConfig | None = None,
    config: PhysicsConfig | None = None,
    workers: int = 1,
) -> list[dict[str, Any]]:
    """:func:`measure_turn` on every (speed, yaw command)."""
    jobs = [(float(v), float(w), vehicle, config) for v in speeds_mps for w in yaw_rates_rps]
    if workers > 1:
        import concurrent.futures as cf
        import multiprocessing

        ctx = multiprocessing.get_context("spawn")
        with cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
            return list(pool.map(_turn_task, jobs))
    return [_turn_task(j) for j in jobs]


def _cell_task(args: tuple) -> dict[str, Any]:
    g, s, c, vehicle, config, kwargs = args
    return measure_cell(g, s, c, vehicle=vehicle, config=config, **kwargs)


def measure_grid(
    grades_deg: tuple[float, ...] = TABLE_GRADES_DEG,
    sides_deg: tuple[float, ...] = TABLE_SIDES_DEG,
    commands_mps: tuple[float, ...] = TABLE_COMMANDS_MPS,
    *,
    vehicle: VehicleConfig | None = None,
    config: PhysicsConfig | None = None,
    workers: int = 1,
    progress: Any = None,
    **cell_kwargs: Any,
) -> list[dict[str, Any]]:
    """:func:`measure_cell` on every (grade, side slope, command), in that nesting order.

    Args:
        grades_deg, sides_deg, commands_mps: the axes.
        vehicle, config: the vehicle and physics (default: the shipped ones).
        workers: processes (each cell is one MuJoCo drive).
        progress: called with no arguments after each cell (a progress bar's advance).
        cell_kwargs: passed to :func:`measure_cell` (``duration_s``, ``r_base``, ...).
    """
    vehicle = vehicle or VehicleConfig()
    config = config or PhysicsConfig()
    jobs = [
        (float(g), float(s), float(c), vehicle, config, cell_kwargs)
        for g in grades_deg
        for s in sides_deg
        for c in commands_mps
    ]
    cells = []
    if workers > 1:
        import concurrent.futures as cf
        import multiprocessing

        ctx = multiprocessing.get_context("spawn")
        with cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
            for res in pool.map(_cell_task, jobs):
                cells.append(res)
                if progress is not None:
                    progress()
    else:
        for job in jobs:
            cells.append(_cell_task(job))
            if progress is not None:
                progress()
    return cells


def table_from_cells(
    cells: list[dict[str, Any]],
    turns: list[dict[str, Any]],
    *,
    vehicle: VehicleConfig | None = None,
    generated_by: str = "mjtestbed vehicle characterize",
    duration_s: float = TABLE_DURATION_S,
    r_base: float = 0.09,
    profile: str = "tracked_diesel",
):
    """The validated mobility table of :func:`measure_grid`'s cells and :func:`measure_turning`'s
    turns.

    Physics puts two rules on the uphill rows that measurement noise (about ±0.02 of the
    ratio) can break: the steady speed ratio never rises with the uphill grade, and a stall
    persists uphill. The table enforces them (a running minimum and a running "or" over the
    uphill grades at each side slope and command); the cells keep the raw values.

    Raises:
        ConfigError: if the table breaks a rule (its axes miss the gradeability, ...).
    """
    from mjtestbed.physics.mobility import FIELDS, TURN_FIELDS, UNITS, parse_table

    vehicle = vehicle or VehicleConfig()
    grades = sorted({c["grade_deg"] for c in cells})
    sides = sorted({c["side_slope_deg"] for c in cells})
    commands = sorted({c["command_mps"] for c in cells})
    ng, ns, nc = len(grades), len(sides), len(commands)
    index = {(c["grade_deg"], c["side_slope_deg"], c["command_mps"]): c for c in cells}
    grids: dict[str, np.ndarray] = {}
    for name in FIELDS:
        a = np.full((ng, ns, nc), np.nan)
        for i, g in enumerate(grades):
            for j, s in enumerate(sides):
                for m, c in enumerate(commands):
                    cell = index.get((g, s, c))
                    if cell is not None:
                        a[i, j, m] = float(cell[name])
        grids[name] = a
    up = [i for i, g in enumerate(grades) if g >= 0.0]
    ratio, stop = grids["speed_ratio"], grids["stopped"] == 1.0
    for a, b in itertools.pairwise(up):
        ratio[b] = np.minimum(ratio[b], ratio[a])
        stop[b] |= stop[a]
    grids["stopped"] = stop
    data = {
        "generated_by": generated_by,
        "notes": "speed_ratio is a running minimum and stopped a running 'or' over uphill grades",
        "conditions": {
            "duration_s": float(duration_s),
            "tick_s": TICK_S,
            "plane_size_m": PLANE_SIZE_M,
            "plane_cell_m": PLANE_CELL_M,
            "r_base": float(r_base),
            "profile": str(profile),
            "controller": "pure pursuit on the line, 6 m lookahead, yaw gain 2, <= 0.8 rad/s",
            "stop_rule": "progress < 25 % of command x duration, drift > 2 m, immobilised, "
            "or rollover",
            "vehicle_config": vehicle.model_dump(mode="json"),
        },
        "units": dict(UNITS),
        "grade_deg": tuple(grades),
        "side_slope_deg": tuple(sides),
        "command_mps": tuple(commands),
    }
    for name in FIELDS:
        a = grids[name]
        data[name] = a.astype(bool).tolist() if name == "stopped" else a.tolist()
    tv = sorted({t["speed_mps"] for t in turns})
    tw = sorted({t["yaw_command_rps"] for t in turns})
    ti = {(t["speed_mps"], t["yaw_command_rps"]): t for t in turns}
    data["turn_speed_mps"] = tuple(tv)
    data["yaw_command_rps"] = tuple(tw)
    for name in TURN_FIELDS:
        data[name] = [
            [float(ti[(v, w)][name]) if (v, w) in ti else math.nan for w in tw] for v in tv
        ]
    return parse_table(data, source="measured")
