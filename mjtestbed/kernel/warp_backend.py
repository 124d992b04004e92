"""The ``warp`` physics backend: the vehicles of many kernel worlds on MuJoCo Warp at once.

``mjtestbed episode run --physics warp`` uses it for one world, and a batch of kernel worlds
(:class:`~mjtestbed.kernel.worlds.Worlds`, Experiment B with ``--physics warp``) shares one
for all of its worlds: it is a :class:`~mjtestbed.kernel.backends.WorldsBackend`. Each
(world, vehicle) runs in a Warp world of its own on its kernel world's map (so a world's
vehicles do not collide with each other here, unlike ``mujoco``); commands, sub-step schedule,
telemetry and the soil under the tracks (a world's soft soil caps its tracks' force and
friction and resists its hull, :func:`~mjtestbed.kernel.mujoco_backend.soft_soil_effect`) are
those of :class:`~mjtestbed.kernel.mujoco_backend.MujocoBackend`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mjtestbed.errors import ConfigError
from mjtestbed.kernel.backends import DriveCommand, Pose2D, VehicleState
from mjtestbed.kernel.config import EpisodeConfig
from mjtestbed.kernel.mujoco_backend import MujocoBackend, soft_soil_effect
from mjtestbed.kernel.scenario import Scenario
from mjtestbed.physics.warp import BatchTelemetry, WarpWorld, ticks_substeps
from mjtestbed.terrain.analysis import TerrainAnalysis


def vehicle_states(tel: BatchTelemetry, rows: Sequence[int] | None = None) -> list[VehicleState]:
    """Kernel :class:`VehicleState` objects of some worlds' telemetry (slip as a magnitude)."""
    rows = range(len(tel.speed_mps)) if rows is None else rows
    out = []
    for i in rows:
        out.append(
            VehicleState(
                position_m=tuple(float(v) for v in tel.position_m[i]),  # type: ignore[arg-type]
                quat_wxyz=tuple(float(v) for v in tel.quat_wxyz[i]),  # type: ignore[arg-type]
                velocity_mps=tuple(float(v) for v in tel.velocity_mps[i]),  # type: ignore[arg-type]
                speed_mps=float(tel.speed_mps[i]),
                slope_deg=float(tel.slope_deg[i]),
                pitch_deg=float(tel.pitch_deg[i]),
                roll_deg=float(tel.roll_deg[i]),
                slip_left=min(1.0, abs(float(tel.slip_left[i]))),
                slip_right=min(1.0, abs(float(tel.slip_right[i]))),
                hull_collision_count=int(tel.hull_collision_count[i]),
                hull_max_force_n=float(tel.hull_max_force_n[i]),
                wheel_contacts=int(tel.wheel_contacts[i]),
                immobilised=bool(tel.immobilised[i]),
            )
        )
    return out


class WarpWorlds:
    """Tracked vehicles on MuJoCo Warp for any number of kernel worlds (slots), one Warp
    world per vehicle, each on its kernel world's map.

    Args:
        templates: one :class:`MujocoBackend` per slot: its heightmap is the slot's map; all
            must agree on the vehicle, physics settings and command limits (the model is one).
        device: ``cpu``, ``cuda`` or None (cuda when present, else cpu with a note).

    Raises:
        ConfigError: the templates differ in vehicle or physics, or a map is paged (it must
            fit one hfield).
    """

    name = "warp"

    def __init__(self, templates: Sequence[MujocoBackend], device: str | None = None) -> None:
        if not templates:
            raise ConfigError("the warp backend needs at least one world")
        t0 = templates[0]
        for t in templates:
            if t.window_posts is not None:
                raise ConfigError(
                    "backend='warp' needs the map in one hfield; this map pages a window "
                    f"(terrain.physics_window_posts={t.window_posts}): use backend='mujoco'"
                )
            same = (
                t.vehicle == t0.vehicle
                and t.physics == t0.physics
                and (t.max_speed, t.max_yaw) == (t0.max_speed, t0.max_yaw)
            )
            if not same:
                raise ConfigError("the warp worlds differ in vehicle or physics settings")
        self.template = t0
        self.templates = list(templates)
        self.dt_s = t0.dt_s
        self.device = device
        maps, index, seen = [], [], {}
        for t in templates:
            key = id(t.heightmap)
            if key not in seen:
                seen[key] = len(maps)
                maps.append(t.heightmap)
            index.append(seen[key])
        self.maps, self.slot_map = maps, index
        self.world: WarpWorld | None = None
        self._rows: list[range] = []  # the Warp worlds of each slot
        self._k = 0

    @classmethod
    def from_configs(
        cls,
        configs: Sequence[EpisodeConfig],
        scenarios: Sequence[Scenario],
        device: str | None = None,
    ) -> WarpWorlds:
        """The backend for kernel worlds of these configs and scenarios (slot ``i`` = world i),
        with the ``mujoco`` backend's settings."""
        return cls(
            [MujocoBackend.from_config(c, s) for c, s in zip(configs, scenarios, strict=True)],
            device=device,
        )

    # the single-world protocol (PhysicsBackend) ------------------------------------------
    def reset(self, spawns: Sequence[Pose2D]) -> list[VehicleState]:
        """:meth:`reset_worlds` for a backend of one slot."""
        return self.reset_worlds([0], [spawns])[0]

    def step(self, commands: Sequence[DriveCommand]) -> list[VehicleState]:
        """:meth:`step_worlds` for a backend of one slot."""
        return self.step_worlds([0], [commands])[0]

    # the many-world protocol (WorldsBackend) ---------------------------------------------
    def reset_worlds(
        self, slots: Sequence[int], spawns: Sequence[Sequence[Pose2D]]
    ) -> list[list[VehicleState]]:
        """Build the Warp worlds of every slot (all slots must be reset together)."""
        if sorted(slots) != list(range(len(self.slot_map))):
            raise ConfigError(
                f"the warp worlds are reset together: got slots {list(slots)} of "
                f"{len(self.slot_map)}"
            )
        by_slot = dict(zip(slots, spawns, strict=True))
        flat, map_index, self._rows = [], [], []
        for slot, m in enumerate(self.slot_map):
            poses = list(by_slot[slot])
            self._rows.append(range(len(flat), len(flat) + len(poses)))
            flat.extend(poses)
            map_index.extend([m] * len(poses))
        t = self.template
        self.world = WarpWorld(
            self.maps,
            np.asarray(flat, np.float64),
            map_index=np.asarray(map_index),
            vehicle=t.vehicle,
            config=t.physics,
            device=self.device,
            soil=self._has_soil(),
        )
        self._k = 0
        return self._states(slots)

    def _has_soil(self) -> bool:
        return any(t.soil is not None for t in self.templates)

    def update_world_soil(self, slot: int, analysis: TerrainAnalysis) -> None:
        """Drive slot ``slot``'s vehicles on the soil of ``analysis`` from the next step (a new
        soil-aware analysis of its terrain, or a slope-only one), as
        :meth:`MujocoBackend.update_soil` does for its world.

        Raises:
            ConfigError: ``analysis`` is of another terrain, or it brings soil to Warp worlds
                built without any (build them on a soil-aware analysis).
        """
        if self.world is not None and not self.world.soil and analysis.soil is not None:
            raise ConfigError(
                "update_world_soil: these Warp worlds were built without soil; start the "
                "episode on a soil-aware terrain"
            )
        self.templates[slot].update_soil(analysis)

    def _apply_soil(self, world: WarpWorld) -> None:
        """Each vehicle's soil for the next tick, from the cell it stands on (NaN: firm)."""
        n = world.nworld
        limit, resist, mu = np.full(n, np.nan), np.zeros(n), np.full(n, np.nan)
        xyz = world.positions_m
        for slot, rows in enumerate(self._rows):
            t = self.templates[slot]
            if t.soil is None or not len(rows):
                continue
            soil, grid = t.soil
            sel = np.asarray(rows)
            ri, ci = grid.rc_arrays(xyz[sel, 0], xyz[sel, 1])
            for k in np.flatnonzero(soil.soft[ri, ci]).tolist():
                f, r, m = soft_soil_effect(soil, grid, t.vehicle, int(ri[k]), int(ci[k]))
                i = sel[k]
                limit[i], resist[i] = f, r
                mu[i] = np.nan if m is None else m
        world.set_soil(limit, resist, self.dt_s, mu)

    def step_worlds(
        self, slots: Sequence[int], commands: Sequence[Sequence[DriveCommand]]
    ) -> list[list[VehicleState]]:
        """One control tick for every Warp world: the slots' vehicles under their commands,
        every other vehicle at rest."""
        world = self.world
        if world is None:
            raise RuntimeError("WarpWorlds.step_worlds before reset_worlds")
        cmd = np.zeros((world.nworld, 2))
        for slot, drive in zip(slots, commands, strict=True):
            cmd[self._rows[slot]] = np.asarray(drive, np.float64).reshape(-1, 2)
        t = self.template
        world.set_twist(
            np.clip(cmd[:, 0], -t.max_speed, t.max_speed), np.clip(cmd[:, 1], -t.max_yaw, t.max_yaw)
        )
        n = ticks_substeps(self._k, self.dt_s, world.timestep_s)
        self._k += 1
        if world.soil:
            self._apply_soil(world)
        if n > 0:
            world.step(n)
        return self._states(slots)

    def _states(self, slots: Sequence[int]) -> list[list[VehicleState]]:
        tel = self.world.telemetry()  # type: ignore[union-attr]
        return [vehicle_states(tel, self._rows[s]) for s in slots]

    def close(self) -> None:
        self.world = None
