"""Synthetic terrains and manifests shared by the twin tests."""

from __future__ import annotations

import numpy as np

from mjtestbed.icd import EntityKind, EntityState, EnvironmentState, ScenarioManifest, WorldBounds
from mjtestbed.terrain.heightmap import Heightmap
from mjtestbed.twin import TwinTerrain

N = 64  # posts per side, 1 m cells


def wall_heightmap() -> Heightmap:
    """Flat ground with a 6 m north-south wall at x = 40 from y = 10 to y = 50."""
    z = np.zeros((N, N), np.float32)
    z[N - 1 - 50 : N - 1 - 10, 40] = 6.0
    return Heightmap.from_array(z, 1.0)


def walled_terrain() -> TwinTerrain:
    """:func:`wall_heightmap`, classified."""
    return TwinTerrain.from_heightmap(wall_heightmap())


def manifest(
    tick: int,
    sut_xy: tuple[float, float],
    others: dict[str, tuple[float, float]],
    *,
    fuel: float = 80.0,
    threat: str = "LOW",
    visibility_m: float = 5000.0,
    heading_deg: float = 90.0,
) -> ScenarioManifest:
    ents = [
        EntityState(
            id="vehicle-0",
            kind=EntityKind.TRACKED_VEHICLE,
            position_m=(sut_xy[0], sut_xy[1], 0.5),
            fuel_pct=fuel,
            status="NOMINAL" if fuel > 20 else "CRITICAL",
            heading_deg=heading_deg,
        )
    ]
    for eid, (x, y) in others.items():
        ents.append(
            EntityState(
                id=eid, kind=EntityKind.WHEELED_VEHICLE, position_m=(x, y, 0.5), fuel_pct=50.0
            )
        )
    return ScenarioManifest(
        scenario_id="twin-test",
        tick=tick,
        sim_time_s=tick / 10.0,
        world_bounds=WorldBounds(
            x_min_m=0.0, y_min_m=0.0, x_max_m=N - 1.0, y_max_m=N - 1.0, z_min_m=-10, z_max_m=50
        ),
        environment=EnvironmentState(
            time_of_day_h=12.0,
            visibility_m=visibility_m,
            fog_density=0.0,
            sun_azimuth_deg=180.0,
            sun_elevation_deg=45.0,
            threat_level=threat,
        ),
        entities=ents,
    )


def episode(n: int = 12) -> list[ScenarioManifest]:
    """The SUT drives east toward the wall; 'near' is on its side, 'behind' past the wall."""
    return [
        manifest(
            k,
            (5.0 + 2.5 * k, 30.0),
            {"near": (20.0, 45.0), "behind": (55.0, 30.0)},
            fuel=90.0 - 7.0 * k,
            threat="HIGH" if k >= n // 2 else "LOW",
        )
        for k in range(n)
    ]
