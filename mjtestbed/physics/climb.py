"""Self-checks of the traction limit: drive up a planar ramp, bisect the gradeability."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from mjtestbed.errors import PhysicsError
from mjtestbed.physics.config import PhysicsConfig, VehicleConfig
from mjtestbed.physics.world import PhysicsWorld
from mjtestbed.terrain.heightmap import Heightmap

RAMP_LENGTH_M = 60.0
RAMP_WIDTH_M = 16.0
RAMP_CELL_M = 1.0
"""A planar ramp is exact at any cell size; coarse cells keep the coplanar contacts few."""


def ramp_heightmap(
    slope_deg: float,
    length_m: float = RAMP_LENGTH_M,
    width_m: float = RAMP_WIDTH_M,
    cell_size_m: float = RAMP_CELL_M,
) -> Heightmap:
    """A plane rising to the east at ``slope_deg`` degrees (row 0 north, origin (0, 0)).

    Raises:
        PhysicsError: for a slope outside [0, 80) degrees.
    """
    if not (math.isfinite(slope_deg) and 0.0 <= slope_deg < 80.0):
        raise PhysicsError(f"slope_deg={slope_deg!r} is outside [0, 80) degrees")
    cols = round(length_m / cell_size_m) + 1
    rows = round(width_m / cell_size_m) + 1
    x = np.arange(cols) * cell_size_m
    elev = np.broadcast_to(x * math.tan(math.radians(slope_deg)), (rows, cols))
    return Heightmap.from_array(elev.astype(np.float32), cell_size_m)


@dataclass(frozen=True)
class ClimbResult:
    """Outcome of one ramp climb.

    Attributes:
        slope_deg: ramp slope in degrees.
        climbed: True when the vehicle advanced up-slope at least ``min_progress`` of the
            commanded distance.
        distance_m: signed distance travelled along the ramp surface (up positive), metres.
        mean_slip: mean of the two tracks' slip ratios over the run.
        max_pitch_deg: largest nose-up pitch seen, degrees.
        duration_s: simulated drive time in seconds (shorter when it slid back).
        command_mps: commanded track speed in m/s.
    """

    slope_deg: float
    climbed: bool
    distance_m: float
    mean_slip: float
    max_pitch_deg: float
    duration_s: float
    command_mps: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return asdict(self)


def climb(
    slope_deg: float,
    *,
    vehicle: VehicleConfig | None = None,
    config: PhysicsConfig | None = None,
    speed_mps: float = 2.0,
    duration_s: float = 8.0,
    min_progress: float = 0.2,
    slide_back_m: float = 3.0,
) -> ClimbResult:
    """Spawn at rest on a planar ramp facing up-slope, drive forward, measure the progress.

    The vehicle is placed on the slope and settled with its tracks braked (on a slope beyond
    the traction limit it already slides back), then commanded ``speed_mps`` for
    ``duration_s``. It climbed when it advanced up-slope at least ``min_progress`` x
    ``speed_mps`` x ``duration_s`` (a steady climb at a fifth of the commanded speed or
    better; near the limit the tracks slip heavily but the hull still gains height). A run
    stops early once the vehicle has slid ``slide_back_m`` down the ramp.

    Raises:
        PhysicsError: for a bad slope or a ramp too short for the run.
    """
    vehicle = vehicle or VehicleConfig()
    config = config or PhysicsConfig()
    hm = ramp_heightmap(slope_deg)
    start_x = 12.0
    if start_x + speed_mps * duration_s > RAMP_LENGTH_M - 6.0:
        raise PhysicsError(
            f"speed_mps={speed_mps} x duration_s={duration_s} overruns the "
            f"{RAMP_LENGTH_M:.0f} m ramp"
        )
    world = PhysicsWorld(hm, [(start_x, RAMP_WIDTH_M / 2.0, 0.0)], vehicle=vehicle, config=config)
    x0 = world.telemetry()[0].position_m[0]
    world.set_tracks(0, speed_mps, speed_mps)
    tick = 0.1
    n_ticks = round(duration_s / tick)
    slips, pitch_max = [], -90.0
    cos_s = math.cos(math.radians(slope_deg))
    for _ in range(n_ticks):
        world.advance(tick)
        t = world.telemetry()[0]
        slips.append(0.5 * (t.slip_left + t.slip_right))
        pitch_max = max(pitch_max, t.pitch_deg)
        if (t.position_m[0] - x0) / cos_s < -slide_back_m:
            break
    x1 = world.telemetry()[0].position_m[0]
    distance = (x1 - x0) / cos_s
    return ClimbResult(
        slope_deg=float(slope_deg),
        climbed=bool(distance >= min_progress * speed_mps * duration_s),
        distance_m=float(distance),
        mean_slip=float(np.mean(slips)),
        max_pitch_deg=float(pitch_max),
        duration_s=round(world.time_s, 6),
        command_mps=float(speed_mps),
    )


def gradeability(
    *,
    vehicle: VehicleConfig | None = None,
    config: PhysicsConfig | None = None,
    lo_deg: float = 5.0,
    hi_deg: float = 60.0,
    tol_deg: float = 0.25,
    **climb_kwargs: Any,
) -> dict[str, Any]:
    """Bisect the steepest ramp the vehicle climbs.

    Returns:
        ``{"max_climbable_deg", "slope_max_deg", "error_deg", "trials": [...]}`` where
        ``max_climbable_deg`` is the steepest slope climbed (within ``tol_deg``).

    Raises:
        PhysicsError: if the vehicle fails ``lo_deg`` or climbs ``hi_deg``.
    """
    vehicle = vehicle or VehicleConfig()
    trials = []

    def ok(s: float) -> bool:
        r = climb(s, vehicle=vehicle, config=config, **climb_kwargs)
        trials.append(r.to_dict())
        return r.climbed

    if not ok(lo_deg):
        raise PhysicsError(f"lo_deg={lo_deg}: the vehicle does not climb even this slope")
    if ok(hi_deg):
        raise PhysicsError(f"hi_deg={hi_deg}: the vehicle climbs it; raise hi_deg")
    lo, hi = lo_deg, hi_deg
    while hi - lo > tol_deg:
        mid = 0.5 * (lo + hi)
        if ok(mid):
            lo = mid
        else:
            hi = mid
    return {
        "max_climbable_deg": round(lo, 3),
        "slope_max_deg": vehicle.slope_max_deg,
        "error_deg": round(lo - vehicle.slope_max_deg, 3),
        "friction": vehicle.friction,
        "trials": trials,
    }
