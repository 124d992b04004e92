"""The ``warp`` physics backend of the serial kernel: one episode's vehicles on MuJoCo Warp.

``mjtestbed episode run --backend warp`` uses it. Each vehicle runs in a world of its own on the
episode's map (so convoy vehicles do not collide with each other here, unlike ``mujoco``);
commands, sub-step schedule and telemetry are those of
:class:`~mjtestbed.kernel.mujoco_backend.MujocoBackend`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mjtestbed.batch.physics import BatchTelemetry, WarpWorld, ticks_substeps
from mjtestbed.errors import ConfigError
from mjtestbed.kernel.backends import DriveCommand, Pose2D, VehicleState
from mjtestbed.kernel.config import EpisodeConfig
from mjtestbed.kernel.mujoco_backend import MujocoBackend
from mjtestbed.kernel.scenario import Scenario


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


class WarpBackend:
    """Tracked vehicles on MuJoCo Warp, one world each, behind the kernel's backend protocol.

    Args:
        template: a :class:`MujocoBackend` whose heightmap, vehicle, physics settings and
            command limits this backend takes.
        device: ``cpu``, ``cuda`` or None (cuda when present, else cpu with a note).
    """

    name = "warp"

    def __init__(self, template: MujocoBackend, device: str | None = None) -> None:
        if template.window_posts is not None:
            raise ConfigError(
                "backend='warp' needs the map in one hfield; this map pages a window "
                f"(terrain.physics_window_posts={template.window_posts}): use backend='mujoco'"
            )
        self.template = template
        self.dt_s = template.dt_s
        self.device = device
        self.world: WarpWorld | None = None
        self._k = 0

    @classmethod
    def from_config(
        cls, config: EpisodeConfig, scenario: Scenario, device: str | None = None
    ) -> WarpBackend:
        """The backend an episode config asks for (the ``mujoco`` backend's settings)."""
        return cls(MujocoBackend.from_config(config, scenario), device=device)

    def reset(self, spawns: Sequence[Pose2D]) -> list[VehicleState]:
        t = self.template
        self.world = WarpWorld(
            [t.heightmap],
            np.asarray(spawns, np.float64),
            vehicle=t.vehicle,
            config=t.physics,
            device=self.device,
        )
        self._k = 0
        return vehicle_states(self.world.telemetry())

    def step(self, commands: Sequence[DriveCommand]) -> list[VehicleState]:
        world = self.world
        if world is None:
            raise RuntimeError("WarpBackend.step before reset")
        cmd = np.asarray(commands, np.float64).reshape(-1, 2)
        t = self.template
        world.set_twist(
            np.clip(cmd[:, 0], -t.max_speed, t.max_speed), np.clip(cmd[:, 1], -t.max_yaw, t.max_yaw)
        )
        n = ticks_substeps(self._k, self.dt_s, world.timestep_s)
        self._k += 1
        if n > 0:
            world.step(n)
        return vehicle_states(world.telemetry())

    def close(self) -> None:
        self.world = None
