"""MuJoCo physics: terrain hfield scenes, the tracked vehicle, the world that steps them.

Public API (the kernel and the CLI import these names)::

    from mjtestbed.physics import PhysicsWorld, Spawn, VehicleConfig, PhysicsConfig
    world = PhysicsWorld(heightmap, [Spawn(x, y, heading)], vehicle=VehicleConfig())
    world.set_twist(0, speed_mps=3.0, yaw_rate_radps=0.1)   # or world.set_tracks(0, l, r)
    world.advance(0.1)                                       # whole sub-steps of timestep_s
    telemetry = world.telemetry()                            # list[VehicleTelemetry]
"""

import os

# Headless by default: dm_control must not probe for an OpenGL context on import.
os.environ.setdefault("MUJOCO_GL", "disable")

from mjtestbed.physics.config import PhysicsConfig, VehicleConfig, load_config
from mjtestbed.physics.scene import Scene, TerrainField, build_scene
from mjtestbed.physics.telemetry import VehicleTelemetry
from mjtestbed.physics.vehicle import TrackedVehicle, slip_ratio, vehicle_mjcf
from mjtestbed.physics.world import PhysicsWorld, Spawn, slope_field_deg

__all__ = [
    "PhysicsConfig",
    "PhysicsWorld",
    "Scene",
    "Spawn",
    "TerrainField",
    "TrackedVehicle",
    "VehicleConfig",
    "VehicleTelemetry",
    "build_scene",
    "load_config",
    "slip_ratio",
    "slope_field_deg",
    "vehicle_mjcf",
]
