"""Shared builders of the DIS tests: manifests with chosen vehicles."""

from __future__ import annotations

import math
from collections.abc import Sequence

from mjtestbed.icd import EntityState, EnvironmentState, ScenarioManifest, WorldBounds

BOUNDS = WorldBounds(
    x_min_m=-5000.0, y_min_m=-5000.0, x_max_m=5000.0, y_max_m=5000.0, z_min_m=-100.0, z_max_m=3000.0
)
ENV = EnvironmentState(
    time_of_day_h=12.0,
    visibility_m=10_000.0,
    fog_density=0.0,
    sun_azimuth_deg=180.0,
    sun_elevation_deg=45.0,
    threat_level="LOW",
)


def quat(yaw_deg: float = 0.0, pitch_up_deg: float = 0.0) -> tuple[float, float, float, float]:
    """Body-to-ENU quaternion [w, x, y, z]: yaw CCW from east, then nose up (about -y)."""
    cy, sy = math.cos(math.radians(yaw_deg) / 2), math.sin(math.radians(yaw_deg) / 2)
    cp, sp = math.cos(math.radians(-pitch_up_deg) / 2), math.sin(math.radians(-pitch_up_deg) / 2)
    # q = q_yaw(z) * q_pitch(y)
    return (cy * cp, -sy * sp, cy * sp, sy * cp)


def vehicle(
    eid: str = "vehicle-0",
    position: Sequence[float] = (0.0, 0.0, 0.0),
    velocity: Sequence[float] = (0.0, 0.0, 0.0),
    yaw_deg: float = 0.0,
    pitch_up_deg: float = 0.0,
    status: str = "NOMINAL",
    kind: str = "TRACKED_VEHICLE",
) -> EntityState:
    """A vehicle entity of a manifest."""
    return EntityState(
        id=eid,
        kind=kind,
        position_m=tuple(float(v) for v in position),
        quat_wxyz=quat(yaw_deg, pitch_up_deg),
        velocity_mps=tuple(float(v) for v in velocity),
        status=status,
    )


def manifest(tick: int, entities: Sequence[EntityState], dt_s: float = 0.1) -> ScenarioManifest:
    """A manifest at ``tick`` (sim time ``tick * dt_s``) holding ``entities``."""
    return ScenarioManifest(
        scenario_id="dis-test",
        tick=tick,
        sim_time_s=tick * dt_s,
        world_bounds=BOUNDS,
        environment=ENV,
        entities=tuple(entities),
    )
