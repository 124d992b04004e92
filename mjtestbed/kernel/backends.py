"""Physics backends for the kernel: the ``PhysicsBackend`` protocol, its state, and ``kinematic``.

Both backends take one ``(forward_mps, yaw_rate_rps)`` command per vehicle per tick and return
one :class:`VehicleState` per vehicle, with the telemetry field names of the physics
``VehicleTelemetry`` and the wire ``TelemetryPacket``. ``mujoco`` (the reference) lives in
:mod:`mjtestbed.kernel.mujoco_backend`; ``kinematic`` is a 2-D unicycle over the same terrain:
speed limited by slope, NO_GO impassable (the paper's "digital twin").
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from mjtestbed.enums import TerrainClass
from mjtestbed.errors import ConfigError, PhysicsError
from mjtestbed.terrain.analysis import TerrainAnalysis


@dataclass(frozen=True)
class VehicleState:
    """Telemetry of one vehicle after a tick (ENU world frame, SI units).

    Attributes mirror the physics ``VehicleTelemetry``: ``position_m`` (x, y, z),
    ``quat_wxyz`` (w, x, y, z), ``velocity_mps`` (x, y, z), ``speed_mps``, ``slope_deg`` (terrain
    slope under the vehicle), ``pitch_deg`` (nose up positive), ``roll_deg``, ``slip_left`` and
    ``slip_right`` (0 = rolling, 1 = spinning in place), ``hull_collision_count``,
    ``hull_max_force_n``, ``wheel_contacts`` and ``immobilised``.
    """

    position_m: tuple[float, float, float]
    quat_wxyz: tuple[float, float, float, float]
    velocity_mps: tuple[float, float, float]
    speed_mps: float
    slope_deg: float
    pitch_deg: float = 0.0
    roll_deg: float = 0.0
    slip_left: float = 0.0
    slip_right: float = 0.0
    hull_collision_count: int = 0
    hull_max_force_n: float = 0.0
    wheel_contacts: int = 0
    immobilised: bool = False

    @property
    def yaw_rad(self) -> float:
        """Heading about +z, rad (0 = east, counter-clockwise)."""
        w, x, y, z = self.quat_wxyz
        return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))

    @classmethod
    def from_telemetry(cls, tel: Any) -> VehicleState:
        """Copy the shared fields from any telemetry object (physics or wire model)."""

        def vec(name: str) -> tuple[float, ...]:
            return tuple(float(v) for v in getattr(tel, name))

        def num(name: str, default: float = 0.0) -> float:
            return float(getattr(tel, name, default) or 0.0)

        return cls(
            position_m=vec("position_m"),  # type: ignore[arg-type]
            quat_wxyz=vec("quat_wxyz"),  # type: ignore[arg-type]
            velocity_mps=vec("velocity_mps"),  # type: ignore[arg-type]
            speed_mps=num("speed_mps"),
            slope_deg=num("slope_deg"),
            pitch_deg=num("pitch_deg"),
            roll_deg=num("roll_deg"),
            slip_left=num("slip_left"),
            slip_right=num("slip_right"),
            hull_collision_count=int(getattr(tel, "hull_collision_count", 0) or 0),
            hull_max_force_n=num("hull_max_force_n"),
            wheel_contacts=int(getattr(tel, "wheel_contacts", 0) or 0),
            immobilised=bool(getattr(tel, "immobilised", False)),
        )


Pose2D = tuple[float, float, float]
"""World (x, y, heading_rad)."""

DriveCommand = tuple[float, float]
"""(forward_mps, yaw_rate_rps)."""


@runtime_checkable
class PhysicsBackend(Protocol):
    """What the kernel needs from a physics engine."""

    name: str
    dt_s: float

    def reset(self, spawns: Sequence[Pose2D]) -> list[VehicleState]:
        """Place one vehicle per spawn pose at rest on the surface; return their states."""

    def step(self, commands: Sequence[DriveCommand]) -> list[VehicleState]:
        """Advance one control tick (``dt_s``, with sub-steps) under one command per vehicle."""

    def close(self) -> None:
        """Release resources."""


class SurfaceGrid:
    """Fast scalar look-ups on a heightmap (cached geometry; the Heightmap API is vectorised).

    Args:
        analysis: the terrain analysis; its heightmap gives the grid.
    """

    def __init__(self, analysis: TerrainAnalysis) -> None:
        hm = analysis.heightmap
        self.rows, self.cols = hm.shape
        self.dx, self.dy = (float(v) for v in hm.cell_size_m)
        self.x0, self.y0 = hm.origin_m
        self.elev = hm.elevation_m.astype(np.float64)
        self.slope = analysis.slope_deg
        self.classes = analysis.classes

    def rc(self, x: float, y: float) -> tuple[int, int] | None:
        """Nearest ``(row, col)`` of world (x, y), or None off the grid."""
        ri = round((self.rows - 1) - (y - self.y0) / self.dy)
        ci = round((x - self.x0) / self.dx)
        if 0 <= ri < self.rows and 0 <= ci < self.cols:
            return ri, ci
        return None

    def rc_clamped(self, x: float, y: float) -> tuple[int, int]:
        """Nearest ``(row, col)``, clamped to the grid."""
        ri = round((self.rows - 1) - (y - self.y0) / self.dy)
        ci = round((x - self.x0) / self.dx)
        return min(max(ri, 0), self.rows - 1), min(max(ci, 0), self.cols - 1)

    def elevation(self, x: float, y: float) -> float:
        """Bilinear elevation at world (x, y), m (clamped to the grid edge)."""
        fr = min(max((self.rows - 1) - (y - self.y0) / self.dy, 0.0), self.rows - 1.0)
        fc = min(max((x - self.x0) / self.dx, 0.0), self.cols - 1.0)
        r0 = min(int(fr), self.rows - 2)
        c0 = min(int(fc), self.cols - 2)
        tr, tc = fr - r0, fc - c0
        e = self.elev
        top = e[r0, c0] * (1 - tc) + e[r0, c0 + 1] * tc
        bot = e[r0 + 1, c0] * (1 - tc) + e[r0 + 1, c0 + 1] * tc
        return float(top * (1 - tr) + bot * tr)


def quat_from_ypr(yaw: float, pitch: float, roll: float) -> tuple[float, float, float, float]:
    """(w, x, y, z) of yaw about +z, then nose-up pitch, then roll (left side up positive)."""
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    # Nose-up pitch is a negative rotation about the body +y (left) axis in ENU.
    cp, sp = math.cos(-pitch / 2), math.sin(-pitch / 2)
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    w = cy * cp * cr + sy * sp * sr
    x = cy * cp * sr - sy * sp * cr
    y = cy * sp * cr + sy * cp * sr
    z = sy * cp * cr - cy * sp * sr
    return (w, x, y, z)


class KinematicBackend:
    """2-D unicycle vehicles on the terrain: slope caps the speed, NO_GO cells stop them.

    The top speed falls linearly with the slope under the vehicle, to
    ``(1 - slope_speed_factor)`` of ``max_speed_mps`` at θ_max. A move whose end point is a
    NO_GO cell (or off the map) is refused: the vehicle stays put with zero speed. A vehicle
    commanded to move that moves slower than ``immobilised_speed_mps`` for
    ``immobilised_time_s`` is flagged ``immobilised``. No slip, no collisions.

    Args:
        analysis: the terrain analysis (its heightmap is the ground).
        dt_s: control tick, s.
        max_speed_mps: top forward speed, m/s.
        max_yaw_rate_rps: top yaw rate, rad/s.
        slope_speed_factor: speed reduction share at θ_max (0..1).
        immobilised_time_s: stuck duration before ``immobilised``, s.
        immobilised_speed_mps: "not moving" threshold, m/s.
        substeps: integration steps per tick.
    """

    name = "kinematic"

    def __init__(
        self,
        analysis: TerrainAnalysis,
        dt_s: float,
        *,
        max_speed_mps: float = 5.0,
        max_yaw_rate_rps: float = 0.8,
        slope_speed_factor: float = 0.7,
        immobilised_time_s: float = 3.0,
        immobilised_speed_mps: float = 0.1,
        substeps: int = 2,
    ) -> None:
        limits = {
            "dt_s": dt_s,
            "max_speed_mps": max_speed_mps,
            "max_yaw_rate_rps": max_yaw_rate_rps,
            "immobilised_time_s": immobilised_time_s,
            "immobilised_speed_mps": immobilised_speed_mps,
        }
        for name, value in limits.items():
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"{name}={value!r} must be a finite number above 0")
        if not (math.isfinite(slope_speed_factor) and 0.0 <= slope_speed_factor <= 1.0):
            raise ConfigError(f"slope_speed_factor={slope_speed_factor!r} is outside [0, 1]")
        if substeps < 1:
            raise ConfigError(f"substeps={substeps} is below 1")
        self.analysis = analysis
        self.hm = analysis.heightmap
        self.dt_s = float(dt_s)
        self.max_speed = float(max_speed_mps)
        self.max_yaw = float(max_yaw_rate_rps)
        self.slope_factor = float(slope_speed_factor)
        self.stuck_limit_s = float(immobilised_time_s)
        self.stuck_speed = float(immobilised_speed_mps)
        self.substeps = int(substeps)
        elev = self.hm.elevation_m.astype(np.float64)
        # np.gradient along rows runs southward (row 0 north): negate for d/dy.
        self._dzdy = -np.gradient(elev, self.hm.dy_m, axis=0)
        self._dzdx = np.gradient(elev, axis=1) / self.hm.dx_m[:, None]
        self._blocked = analysis.classes == TerrainClass.NO_GO
        self.grid = SurfaceGrid(analysis)
        self._poses: list[list[float]] = []
        self._stuck_s: list[float] = []

    # geometry ---------------------------------------------------------------------------
    def _rc(self, x: float, y: float) -> tuple[int, int] | None:
        return self.grid.rc(x, y)

    def _free(self, x: float, y: float) -> bool:
        rc = self._rc(x, y)
        return rc is not None and not self._blocked[rc]

    def _state(self, pose: list[float], speed: float, immobilised: bool) -> VehicleState:
        x, y, yaw = pose
        rc = self._rc(x, y)
        if rc is None:
            raise PhysicsError(f"vehicle at ({x:.1f}, {y:.1f}) left the map {self.hm.extent_m}")
        r, c = rc
        gx, gy = self._dzdx[r, c], self._dzdy[r, c]
        ch, sh = math.cos(yaw), math.sin(yaw)
        pitch = math.atan(gx * ch + gy * sh)
        roll = math.atan(-gx * sh + gy * ch)
        z = self.grid.elevation(x, y)
        cp = math.cos(pitch)
        vel = (speed * cp * ch, speed * cp * sh, speed * math.sin(pitch))
        return VehicleState(
            position_m=(x, y, z),
            quat_wxyz=quat_from_ypr(yaw, pitch, roll),
            velocity_mps=vel,
            speed_mps=abs(speed),
            slope_deg=float(self.analysis.slope_deg[r, c]),
            pitch_deg=math.degrees(pitch),
            roll_deg=math.degrees(roll),
            immobilised=immobilised,
        )

    # protocol ---------------------------------------------------------------------------
    def reset(self, spawns: Sequence[Pose2D]) -> list[VehicleState]:
        self._poses = []
        for x, y, yaw in spawns:
            if self._rc(x, y) is None:
                raise PhysicsError(
                    f"spawn ({x:.1f}, {y:.1f}) is outside the map {self.hm.extent_m}"
                )
            self._poses.append([float(x), float(y), float(yaw)])
        self._stuck_s = [0.0] * len(self._poses)
        return [self._state(p, 0.0, False) for p in self._poses]

    def step(self, commands: Sequence[DriveCommand]) -> list[VehicleState]:
        if len(commands) != len(self._poses):
            raise PhysicsError(f"got {len(commands)} commands for {len(self._poses)} vehicles")
        out = []
        h = self.dt_s / self.substeps
        theta_max = self.analysis.slope_max_deg
        for i, (fwd, yaw_rate) in enumerate(commands):
            pose = self._poses[i]
            fwd = max(-self.max_speed, min(self.max_speed, float(fwd)))
            yaw_rate = max(-self.max_yaw, min(self.max_yaw, float(yaw_rate)))
            dist = 0.0
            for _ in range(self.substeps):
                x, y, yaw = pose
                r, c = self._rc(x, y) or (0, 0)
                theta = min(float(self.analysis.slope_deg[r, c]), theta_max)
                v_lim = self.max_speed * (1.0 - self.slope_factor * theta / theta_max)
                v = max(-v_lim, min(v_lim, fwd))
                yaw = (yaw + yaw_rate * h + math.pi) % (2 * math.pi) - math.pi
                nx, ny = x + v * h * math.cos(yaw), y + v * h * math.sin(yaw)
                if not self._free(nx, ny):
                    # NO_GO (or the map edge) is a wall: slide along it if one axis is free.
                    if abs(nx - x) >= abs(ny - y):
                        order = ((nx, y), (x, ny))
                    else:
                        order = ((x, ny), (nx, y))
                    nx, ny = next((p for p in order if self._free(*p)), (x, y))
                dist += math.hypot(nx - x, ny - y)
                pose[:] = [nx, ny, yaw]
            speed = math.copysign(dist / self.dt_s, fwd) if fwd else 0.0
            if abs(fwd) > self.stuck_speed and abs(speed) < self.stuck_speed:
                self._stuck_s[i] += self.dt_s
            else:
                self._stuck_s[i] = 0.0
            out.append(self._state(pose, speed, self._stuck_s[i] >= self.stuck_limit_s - 1e-9))
        return out

    def close(self) -> None:
        self._poses = []
