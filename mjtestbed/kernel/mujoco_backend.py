"""The ``mujoco`` physics backend: the physics :class:`PhysicsWorld` behind the protocol."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from mjtestbed.kernel.backends import (
    DriveCommand,
    Pose2D,
    SurfaceGrid,
    VehicleState,
    check_same_terrain,
    soil_traction,
)
from mjtestbed.kernel.config import EpisodeConfig
from mjtestbed.kernel.scenario import Scenario
from mjtestbed.physics import PhysicsConfig, PhysicsWorld, Spawn, VehicleConfig
from mjtestbed.physics.paging import DEFAULT_WINDOW_POSTS, HeightfieldPager, needs_paging
from mjtestbed.physics.vehicle import soil_forces, soil_friction
from mjtestbed.terrain.analysis import TerrainAnalysis
from mjtestbed.terrain.heightmap import Heightmap

if TYPE_CHECKING:
    from mjtestbed.terrain.soil.traction import SoilTraction


class MujocoBackend:
    """Tracked vehicles on the terrain heightfield in MuJoCo (the reference backend).

    The world is built at :meth:`reset` (scene compile plus a settle with tracks braked). Each
    :meth:`step` commands forward speed and yaw rate (skid steering, clipped to the platform
    limits) and advances one control tick of whole physics sub-steps.

    Args:
        heightmap: the terrain.
        dt_s: control tick, s (a multiple of the physics timestep).
        vehicle: physics vehicle config (θ_max and the traction margin set μ).
        physics: solver and resampling settings.
        max_speed_mps: forward speed limit of the commands, m/s.
        max_yaw_rate_rps: yaw-rate limit of the commands, rad/s.
        window_posts: page the hfield: a window of this many posts a side follows the
            vehicles over the map (:mod:`mjtestbed.physics.paging`); None builds the whole map.
        soil: a soil-aware analysis of ``heightmap`` (None: slope alone, the paper's). Each
            tick, a vehicle on soft soil gets its tracks' force capped and a motion
            resistance on the hull (:func:`mjtestbed.physics.vehicle.soil_forces`, from the
            soil of its cell); on firm soil nothing changes.
    """

    name = "mujoco"

    def __init__(
        self,
        heightmap: Heightmap,
        dt_s: float,
        *,
        vehicle: VehicleConfig | None = None,
        physics: PhysicsConfig | None = None,
        max_speed_mps: float = 5.0,
        max_yaw_rate_rps: float = 0.8,
        window_posts: int | None = None,
        soil: TerrainAnalysis | None = None,
    ) -> None:
        self.heightmap = heightmap
        self.window_posts = window_posts
        self.pager: HeightfieldPager | None = None
        self.dt_s = float(dt_s)
        self.vehicle = vehicle or VehicleConfig()
        self.physics = physics or PhysicsConfig()
        self.max_speed = float(max_speed_mps)
        self.max_yaw = float(max_yaw_rate_rps)
        self.world: PhysicsWorld | None = None
        self._k = 0
        self._soil = None
        self._grid: SurfaceGrid | None = None
        self._on_soil: list[bool] = []
        if soil is not None:
            self.update_soil(soil)

    def update_soil(self, analysis: TerrainAnalysis) -> None:
        """Drive on the soil of ``analysis`` from the next step (a slope-only analysis removes
        it; a vehicle on soft soil gets its firm-ground tracks back at its next step).

        Raises:
            ConfigError: ``analysis`` is of another terrain (its shape differs).
        """
        check_same_terrain(analysis, self.heightmap.shape)
        self._soil = soil_traction(analysis)
        self._grid = SurfaceGrid(analysis)

    @property
    def soil(self) -> tuple[SoilTraction, SurfaceGrid] | None:
        """The soil its vehicles drive on and the grid that reads it (None: slope alone)."""
        if self._soil is None or self._grid is None:
            return None
        return self._soil, self._grid

    @classmethod
    def from_config(cls, config: EpisodeConfig, scenario: Scenario) -> MujocoBackend:
        """The backend an episode config asks for."""
        v = config.vehicle
        t = config.terrain
        cell = t.physics_cell_size_m or scenario.heightmap.cell_size_m[0]
        posts = t.physics_window_posts
        if posts is None and needs_paging(scenario.heightmap, cell):
            posts = DEFAULT_WINDOW_POSTS
        return cls(
            scenario.heightmap,
            config.dt_s,
            vehicle=VehicleConfig(
                slope_max_deg=config.terrain.slope_max_deg,
                traction_margin_deg=v.traction_margin_deg,
                immobile_time_s=v.immobilised_time_s,
                immobile_speed_mps=v.immobilised_speed_mps,
                immobile_command_mps=v.immobilised_command_mps,
                immobile_progress_m=v.immobilised_progress_m,
                immobile_progress_window_s=v.immobilised_progress_window_s,
            ),
            physics=PhysicsConfig(physics_cell_size_m=config.terrain.physics_cell_size_m),
            max_speed_mps=v.max_speed_mps,
            max_yaw_rate_rps=v.max_yaw_rate_rps,
            window_posts=posts,
            soil=scenario.analysis if scenario.analysis.soil is not None else None,
        )

    def reset(self, spawns: Sequence[Pose2D]) -> list[VehicleState]:
        spawn_list = [Spawn(float(x), float(y), float(h)) for x, y, h in spawns]
        terrain, physics, self.pager = self.heightmap, self.physics, None
        if self.window_posts is not None:
            physics = physics.model_copy(update={"boundary_walls": False})
            self.pager = HeightfieldPager(
                self.heightmap,
                physics.physics_cell_size_m or self.heightmap.cell_size_m[0],
                self.window_posts,
                wall_height_m=physics.nodata_wall_height_m,
                base_m=physics.hfield_base_m,
            )
            terrain = self.pager.initial_field(np.array([(s.x_m, s.y_m) for s in spawn_list]))
        self.world = PhysicsWorld(
            terrain, spawn_list, vehicle=self.vehicle, config=physics, pager=self.pager
        )
        self._k = 0
        self._on_soil = [False] * len(spawn_list)
        return self._states()

    def _states(self) -> list[VehicleState]:
        assert self.world is not None
        return [_state(t) for t in self.world.telemetry()]

    def step(self, commands: Sequence[DriveCommand]) -> list[VehicleState]:
        world = self.world
        if world is None:
            raise RuntimeError("MujocoBackend.step before reset")
        for i, (fwd, yaw_rate) in enumerate(commands):
            v = max(-self.max_speed, min(self.max_speed, float(fwd)))
            w = max(-self.max_yaw, min(self.max_yaw, float(yaw_rate)))
            world.set_twist(i, v, w)
        # Whole physics sub-steps on a fixed schedule: tick k ends at round(k·dt/timestep)
        # sub-steps, so rates whose period is not a multiple of the timestep (60 Hz at 5 ms)
        # keep exact long-run time.
        ts = world.timestep_s
        n = round((self._k + 1) * self.dt_s / ts) - round(self._k * self.dt_s / ts)
        self._k += 1
        apply_soil_to_tracks(world, self._soil, self._grid, self._on_soil, self.dt_s)
        if n > 0:
            world.step(n)
        return self._states()

    def close(self) -> None:
        self.world = None


def apply_soil_to_tracks(
    world: PhysicsWorld,
    soil: SoilTraction | None,
    grid: SurfaceGrid | None,
    on_soil: list[bool],
    dt_s: float,
) -> None:
    """Before a control tick of ``dt_s``: each vehicle's track force limit and motion
    resistance from the soil of its cell (:func:`mjtestbed.physics.vehicle.soil_forces`).

    ``soil`` is :func:`~mjtestbed.kernel.backends.soil_traction` of the analysis ``grid`` reads
    (None: no soil); ``on_soil[i]`` says vehicle ``i`` is on soft soil now (updated here), so a
    vehicle leaving soft soil, or a soil removed, gives it its firm-ground tracks back.
    """
    if soil is None and not any(on_soil):
        return
    for i, v in enumerate(world.vehicles):
        if soil is not None and grid is not None:
            x, y, _ = v.position_m
            r, c = grid.rc_clamped(float(x), float(y))
            if soil.soft[r, c]:
                pull, resist, friction = soft_soil_effect(soil, grid, v.config, r, c)
                v.set_soil(pull, resist, dt_s, friction)
                on_soil[i] = True
                continue
        if on_soil[i]:
            v.set_soil(None, 0.0)
            on_soil[i] = False


def soft_soil_effect(
    soil: SoilTraction, grid: SurfaceGrid, config: VehicleConfig, r: int, c: int
) -> tuple[float, float, float | None]:
    """What the soft soil of cell ``(r, c)`` does to a vehicle of ``config``: ``(track force
    limit N, hull resistance N, track wheels' friction or None)``, the arguments of
    :meth:`~mjtestbed.physics.vehicle.TrackedVehicle.set_soil` (both MuJoCo backends use it)."""
    g = 0.0 if soil.bogged(r, c) else soil.gradeability_deg(r, c)
    slope = float(grid.slope[r, c])
    extra = float(soil.extra_resistance[r, c])
    pull, resist = soil_forces(config, g, extra, slope)
    return pull, resist, soil_friction(config, g, extra)


def _state(t) -> VehicleState:
    """A kernel VehicleState from a physics VehicleTelemetry (slip as a magnitude in [0, 1])."""
    return VehicleState(
        position_m=tuple(float(v) for v in t.position_m),  # type: ignore[arg-type]
        quat_wxyz=tuple(float(v) for v in t.quat_wxyz),  # type: ignore[arg-type]
        velocity_mps=tuple(float(v) for v in t.velocity_mps),  # type: ignore[arg-type]
        speed_mps=float(t.speed_mps),
        slope_deg=float(t.slope_deg),
        pitch_deg=float(t.pitch_deg),
        roll_deg=float(t.roll_deg),
        slip_left=min(1.0, abs(float(t.slip_left))),
        slip_right=min(1.0, abs(float(t.slip_right))),
        hull_collision_count=int(t.hull_collision_count),
        hull_max_force_n=float(t.hull_max_force_n) if math.isfinite(t.hull_max_force_n) else 0.0,
        wheel_contacts=int(t.wheel_contacts),
        immobilised=bool(t.immobilised),
    )
