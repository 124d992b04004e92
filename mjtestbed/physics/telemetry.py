"""Per-tick vehicle telemetry read from the physics (the fields the UDP 3001 packet carries)."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any


@dataclass(frozen=True)
class VehicleTelemetry:
    """One vehicle's state at one instant, measured from the MuJoCo simulation.

    Frames: world ENU metres (x east, y north, z up); the hull frame is x forward, y left,
    z up with its origin on the centre line at road-wheel axle height.

    Attributes:
        vehicle_id: index of the vehicle in its world (0-based).
        sim_time_s: simulation time in seconds.
        position_m: hull origin (x, y, z) in world metres.
        quat_wxyz: hull orientation quaternion (w, x, y, z), MuJoCo order.
        velocity_mps: hull origin linear velocity (vx, vy, vz) in world m/s.
        speed_mps: magnitude of ``velocity_mps`` in m/s (≥ 0).
        slope_deg: terrain slope under the hull origin in degrees, from the heightmap
            (central differences, the NO_GO criterion), 0 outside the map.
        pitch_deg: hull pitch in degrees, nose up positive.
        roll_deg: hull roll in degrees, right side down (left side up) positive.
        heading_rad: hull yaw in radians, counter-clockwise from east (+x).
        track_speed_left_mps: left track surface speed in m/s (wheel speed × radius).
        track_speed_right_mps: right track surface speed in m/s.
        slip_left: left track slip ratio (v_track − v_ground) / max(|v_track|, |v_ground|),
            clipped to [−1, 1]: 0 free rolling, 1 track spinning with the hull stalled,
            negative when the ground runs faster than the track (skidding). 0 when both
            speeds are below 0.05 m/s.
        slip_right: right track slip ratio, as ``slip_left``.
        hull_collision_count: active contacts between the hull and anything (terrain,
            walls, other vehicles).
        hull_max_force_n: largest normal force among those contacts in N (0 when none).
        hull_collision_geoms: sorted names of the other geoms touching the hull
            (``terrain`` or ``vehicle_3/hull``).
        wheel_contacts: number of the vehicle's 10 road wheels in contact with anything
            (the raised sprockets and idlers are not counted).
        immobilised: commanded to move (a track command above ``immobile_command_mps``) yet
            slower than ``immobile_speed_mps`` for ``immobile_time_s``; or commanded to move
            for ``immobile_progress_window_s`` with under ``immobile_progress_m`` of forward
            progress (sliding or slewing with spinning tracks); or tipped over.
        tipped_over: hull tilt from vertical beyond ``tip_over_deg``.
        commanded_left_mps: left track speed command in m/s.
        commanded_right_mps: right track speed command in m/s.
    """

    vehicle_id: int
    sim_time_s: float
    position_m: tuple[float, float, float]
    quat_wxyz: tuple[float, float, float, float]
    velocity_mps: tuple[float, float, float]
    speed_mps: float
    slope_deg: float
    pitch_deg: float
    roll_deg: float
    heading_rad: float
    track_speed_left_mps: float
    track_speed_right_mps: float
    slip_left: float
    slip_right: float
    hull_collision_count: int
    hull_max_force_n: float
    hull_collision_geoms: tuple[str, ...]
    wheel_contacts: int
    immobilised: bool
    tipped_over: bool
    commanded_left_mps: float
    commanded_right_mps: float

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dict (tuples become lists)."""
        d = asdict(self)
        for k, v in d.items():
            if isinstance(v, tuple):
                d[k] = list(v)
        return d
