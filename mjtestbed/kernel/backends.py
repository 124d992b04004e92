"""Physics backends for the kernel: the ``PhysicsBackend`` protocol, its state, and ``kinematic``.

Both backends take one ``(forward_mps, yaw_rate_rps)`` command per vehicle per tick and return
one :class:`VehicleState` per vehicle, with the telemetry field names of the physics
``VehicleTelemetry`` and the wire ``TelemetryPacket``. ``mujoco`` (the reference) lives in
:mod:`mjtestbed.kernel.mujoco_backend`; ``kinematic`` is a 2-D unicycle over the same terrain:
speed limited by slope, NO_GO impassable (the paper's "digital twin").
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from mjtestbed.enums import TerrainClass
from mjtestbed.errors import ConfigError, PhysicsError
from mjtestbed.terrain.analysis import TerrainAnalysis

if TYPE_CHECKING:
    from mjtestbed.physics.soil_mobility import SoilMobility
    from mjtestbed.terrain.soil.traction import SoilTraction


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


@runtime_checkable
class WorldsBackend(Protocol):
    """A backend that steps the vehicles of many worlds in one call (MuJoCo Warp's worlds).

    Each kernel world that uses it holds a slot (``backend_slot``); the tick hands the backend
    the slots of the worlds that tick, with their spawn poses or drives, in one call.
    """

    name: str
    dt_s: float

    def reset_worlds(
        self, slots: Sequence[int], spawns: Sequence[Sequence[Pose2D]]
    ) -> list[list[VehicleState]]:
        """Place every slot's vehicles; their states, per slot."""

    def step_worlds(
        self, slots: Sequence[int], commands: Sequence[Sequence[DriveCommand]]
    ) -> list[list[VehicleState]]:
        """Advance one control tick: the given slots under their commands, the others at rest;
        the given slots' states."""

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

    def rc_arrays(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`rc_clamped` of arrays of world positions (the same rounding, half to even)."""
        ri = np.rint((self.rows - 1) - (np.asarray(y) - self.y0) / self.dy)
        ci = np.rint((np.asarray(x) - self.x0) / self.dx)
        ri = np.clip(ri, 0, self.rows - 1).astype(np.intp)
        return ri, np.clip(ci, 0, self.cols - 1).astype(np.intp)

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


_TRACTION: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def soil_traction(analysis: TerrainAnalysis) -> SoilTraction | None:
    """The vehicle's traction on ``analysis.soil`` (computed once per soil and shared by the
    kernel and its backend); None on the paper's slope-only terrain (the soil package is then
    not imported)."""
    if analysis.soil is None:
        return None
    soil = _TRACTION.get(analysis.soil)
    if soil is None:
        from mjtestbed.terrain.soil.traction import SoilTraction

        soil = SoilTraction.of(analysis)
        assert soil is not None
        _TRACTION[analysis.soil] = soil
    soil.check_shape(analysis.shape)
    return soil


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


TRACK_GAUGE_M = 2.31
"""Distance between the track centre lines of the shipped vehicle, m (``vehicle.xml``): the
kinematic backend derives the track commands of a twist from it, as the MuJoCo vehicle does,
so both backends apply the same "commanded to move" rule."""

KINEMATIC_MODELS = ("table", "linear")
"""Speed rules of the kinematic backend: ``table`` (the MuJoCo vehicle's mobility table) and
``linear`` (the speed falls linearly with the slope under the vehicle; the pre-issue-14 twin)."""

FOOTPRINT_CELLS_M = 5.0
"""Side of the square the table model averages the terrain gradient over, m: about the
vehicle's 4.9 m track footprint (the tracks stand on the plane of the ground under them, not
on the slope of one cell)."""


@dataclass(frozen=True)
class Immobilisation:
    """The immobilisation rule shared by both backends (the kernel config's ``[vehicle]``).

    A vehicle is *commanded to move* while a track command (``v ∓ ω·gauge/2``) exceeds
    ``command_mps``. It is immobilised when commanded to move yet slower than ``speed_mps`` for
    ``time_s`` (slower in the hull and in the tracks' sweep of a turn on the spot,
    ``|ω|·gauge/2``: a pivot turn is motion), or commanded to move for the whole
    ``progress_window_s`` with under ``progress_m`` of forward progress (``progress_m = 0``
    disables the second rule).
    """

    speed_mps: float = 0.1
    time_s: float = 3.0
    command_mps: float = 0.2
    progress_m: float = 2.0
    progress_window_s: float = 45.0
    progress_samples: int = 45

    def check(self) -> None:
        """Raise ConfigError naming a bad value."""
        for name in ("speed_mps", "time_s", "progress_window_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"immobilised_{name}={v!r} must be a finite number above 0")
        for name in ("command_mps", "progress_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"immobilised_{name}={v!r} must be a finite number >= 0")
        if self.progress_samples < 2:
            raise ConfigError(f"immobilised_progress_samples={self.progress_samples} is below 2")


class _Stuck:
    """Per-vehicle state of the :class:`Immobilisation` rule (mirrors the MuJoCo vehicle's)."""

    def __init__(self, rule: Immobilisation) -> None:
        self.rule = rule
        self.slow_s = 0.0
        self.commanded_s = 0.0
        self.clock_s = 0.0
        self.inc = [0.0] * rule.progress_samples
        self.k = 0
        self.filled = 0
        self.last: tuple[float, float, float] | None = None
        self.no_progress = False

    def update(self, dt: float, commanded: bool, speed: float, pose, sign: float) -> bool:
        r = self.rule
        self.slow_s = self.slow_s + dt if commanded and speed < r.speed_mps else 0.0
        self.commanded_s = self.commanded_s + dt if commanded else 0.0
        interval = r.progress_window_s / r.progress_samples
        self.clock_s += dt
        if self.last is None or self.clock_s >= interval - 1e-9:
            self.clock_s = max(0.0, self.clock_s - interval)
            x, y, yaw = pose
            if self.last is not None:
                lx, ly, lyaw = self.last
                ux, uy = math.cos(yaw) + math.cos(lyaw), math.sin(yaw) + math.sin(lyaw)
                n = math.hypot(ux, uy)
                ux, uy = (ux / n, uy / n) if n > 1e-6 else (math.cos(yaw), math.sin(yaw))
                self.inc[self.k] = sign * ((x - lx) * ux + (y - ly) * uy)
                self.k = (self.k + 1) % len(self.inc)
                self.filled = min(self.filled + 1, len(self.inc))
            self.last = (x, y, yaw)
            self.no_progress = (
                r.progress_m > 0.0
                and self.filled == len(self.inc)
                and self.commanded_s >= r.progress_window_s - 1e-9
                and sum(self.inc) < r.progress_m
            )
        if not commanded:
            self.no_progress = False
        return self.slow_s >= r.time_s - 1e-9 or self.no_progress


def check_same_terrain(analysis: TerrainAnalysis, shape: tuple[int, ...]) -> None:
    """Raise ConfigError unless ``analysis`` (a backend's new soil) is of a terrain of
    ``shape``, the backend's."""
    if analysis.shape != shape:
        raise ConfigError(
            f"update_soil: analysis.shape {analysis.shape} differs from the backend's terrain "
            f"{shape}"
        )


class KinematicBackend:
    """2-D unicycle vehicles on the terrain (the paper's "digital twin"), two speed models.

    ``model="table"`` (the default) drives by the MuJoCo vehicle's mobility table
    (:mod:`mjtestbed.physics.mobility`): each sub-step reads the grade along the direction of
    travel and the side slope of the ground under the vehicle (the terrain gradient averaged
    over its footprint), and sets the ground speed to ``command × speed_ratio``, approached
    with the first-order lag of the table's rise time; where the table says the vehicle
    stalls (above its gradeability) it stops or slides back, and on a side slope it drifts
    down-slope at ``drift_mps``. It turns at the table's achieved share of the commanded yaw
    rate (skid steering: a dead band below about 0.2 rad/s), reached with its rise time. The
    reported speed is the ground speed times the table's ``speed_reading_ratio`` (the hull
    speed MuJoCo reports, which the fuel formula burns on). Only nodata and the map edge are
    walls: as in MuJoCo, NO_GO is terrain, not a wall.

    ``model="linear"`` is the pre-issue-14 twin: the top speed falls linearly with the slope
    under the vehicle, to ``(1 - slope_speed_factor)`` of ``max_speed_mps`` at θ_max, and a move
    into a NO_GO cell (or off the map) is refused (it slides along the wall).

    On a soil-aware analysis (``analysis.soil``) each sub-step reads the cell's soil
    (:class:`~mjtestbed.terrain.soil.traction.SoilTraction`): on firm soil nothing changes; on
    soft soil the table is read at the equivalent firm grade (the climb stalls at the soil's
    gradeability ``atan(D/W)``; the extra motion resistance slows it as a grade would), its
    target speed and yaw rate are scaled by the soil calibration measured in MuJoCo
    (:mod:`mjtestbed.physics.soil_mobility`), and where RCI < VCI1 the vehicle is bogged (no
    ground speed, slip 1). The linear model takes
    the same equivalent grade for its speed limit, and 0 where bogged. Without soil the code
    path is the paper's. :meth:`update_soil` swaps the soil mid-episode.

    Both models flag ``immobilised`` by the :class:`Immobilisation` rule the MuJoCo vehicle
    uses. No randomness: the same commands give the same states.

    Args:
        analysis: the terrain analysis (its heightmap is the ground).
        dt_s: control tick, s.
        max_speed_mps: top forward speed, m/s.
        max_yaw_rate_rps: top yaw rate, rad/s.
        slope_speed_factor: linear model: speed reduction share at θ_max (0..1).
        immobilised_time_s: stuck duration before ``immobilised``, s.
        immobilised_speed_mps: "not moving" threshold, m/s.
        substeps: integration steps per tick.
        model: ``"table"`` or ``"linear"``.
        table: the mobility table (default: the shipped vehicle's); table model only.
        immobilisation: the full rule (overrides the two ``immobilised_*`` arguments).
        soil_mobility: the twin's soil calibration (default: the shipped vehicle's,
            :mod:`mjtestbed.physics.soil_mobility`); table model on soft soil only.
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
        model: str = "table",
        table: Any = None,
        immobilisation: Immobilisation | None = None,
        soil_mobility: SoilMobility | None = None,
    ) -> None:
        limits = {
            "dt_s": dt_s,
            "max_speed_mps": max_speed_mps,
            "max_yaw_rate_rps": max_yaw_rate_rps,
        }
        for name, value in limits.items():
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"{name}={value!r} must be a finite number above 0")
        if not (math.isfinite(slope_speed_factor) and 0.0 <= slope_speed_factor <= 1.0):
            raise ConfigError(f"slope_speed_factor={slope_speed_factor!r} is outside [0, 1]")
        if substeps < 1:
            raise ConfigError(f"substeps={substeps} is below 1")
        if model not in KINEMATIC_MODELS:
            raise ConfigError(f"kinematic_model={model!r} is not one of table, linear")
        if immobilisation is None:
            immobilisation = Immobilisation(
                speed_mps=immobilised_speed_mps, time_s=immobilised_time_s
            )
        immobilisation.check()
        self.immobilisation = immobilisation
        self.analysis = analysis
        self.hm = analysis.heightmap
        self.dt_s = float(dt_s)
        self.max_speed = float(max_speed_mps)
        self.max_yaw = float(max_yaw_rate_rps)
        self.slope_factor = float(slope_speed_factor)
        self.stuck_limit_s = immobilisation.time_s
        self.stuck_speed = immobilisation.speed_mps
        self.substeps = int(substeps)
        self.model = model
        elev = self.hm.elevation_m.astype(np.float64)
        # np.gradient along rows runs southward (row 0 north): negate for d/dy.
        self._dzdy = -np.gradient(elev, self.hm.dy_m, axis=0)
        self._dzdx = np.gradient(elev, axis=1) / self.hm.dx_m[:, None]
        self._blocked = analysis.classes == TerrainClass.NO_GO
        self.grid = SurfaceGrid(analysis)
        self.lookup = None
        if model == "table":
            from scipy.ndimage import uniform_filter

            from mjtestbed.physics.mobility import MobilityLookup, cached_table

            self.lookup = MobilityLookup(cached_table() if table is None else table)
            self._side_scale = self.lookup.table.scale("side_slope_scale")
            self._yaw_scale = self.lookup.table.scale("yaw_rate_scale")
            self._reading_scale = self.lookup.table.scale("speed_reading_scale")
            cell = float(np.mean(self.hm.cell_size_m))
            size = max(1, round(FOOTPRINT_CELLS_M / cell))
            self._gx = uniform_filter(self._dzdx, size=size, mode="nearest")
            self._gy = uniform_filter(self._dzdy, size=size, mode="nearest")
            self._blocked = ~np.isfinite(elev) | np.asarray(self.hm.nodata, bool)
        self._soil = soil_traction(analysis)
        self._soil_twin = soil_mobility
        self._poses: list[list[float]] = []
        self._stuck: list[_Stuck] = []
        self._v: list[float] = []
        self._w: list[float] = []
        self._slip: list[float] = []

    def update_soil(self, analysis: TerrainAnalysis) -> None:
        """Drive on the soil of ``analysis`` from the next step: a new soil-aware analysis of
        the same terrain (rain reclassified it), or a slope-only one (no soil).

        Raises:
            ConfigError: ``analysis`` is of another terrain (its shape differs).
        """
        check_same_terrain(analysis, self.analysis.shape)
        soil = soil_traction(analysis)
        self.analysis = analysis
        self.grid.classes = analysis.classes
        if self.lookup is None:
            self._blocked = analysis.classes == TerrainClass.NO_GO
        self._soil = soil

    # geometry ---------------------------------------------------------------------------
    def _rc(self, x: float, y: float) -> tuple[int, int] | None:
        return self.grid.rc(x, y)

    def _free(self, x: float, y: float) -> bool:
        rc = self._rc(x, y)
        return rc is not None and not self._blocked[rc]

    def _state(
        self, pose: list[float], speed: float, immobilised: bool, reading: float = 1.0
    ) -> VehicleState:
        x, y, yaw = pose
        rc = self._rc(x, y)
        if rc is None:
            raise PhysicsError(f"vehicle at ({x:.1f}, {y:.1f}) left the map {self.hm.extent_m}")
        r, c = rc
        if self.lookup is not None:
            gx, gy = self._gx[r, c], self._gy[r, c]
        else:
            gx, gy = self._dzdx[r, c], self._dzdy[r, c]
        ch, sh = math.cos(yaw), math.sin(yaw)
        pitch = math.atan(gx * ch + gy * sh)
        roll = math.atan(-gx * sh + gy * ch)
        z = self.grid.elevation(x, y)
        cp = math.cos(pitch)
        # speed is the horizontal ground speed (signed by the direction of travel)
        vel = (speed * ch, speed * sh, speed * math.tan(pitch))
        shown = abs(speed) * reading if self.lookup is not None else abs(speed)
        if self.lookup is None:
            vel = (speed * cp * ch, speed * cp * sh, speed * math.sin(pitch))
        return VehicleState(
            position_m=(x, y, z),
            quat_wxyz=quat_from_ypr(yaw, pitch, roll),
            velocity_mps=vel,
            speed_mps=shown,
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
        self._stuck = [_Stuck(self.immobilisation) for _ in self._poses]
        self._v = [0.0] * len(self._poses)
        self._w = [0.0] * len(self._poses)
        self._slip = [0.0] * len(self._poses)
        return [self._state(p, 0.0, False) for p in self._poses]

    def step(self, commands: Sequence[DriveCommand]) -> list[VehicleState]:
        if len(commands) != len(self._poses):
            raise PhysicsError(f"got {len(commands)} commands for {len(self._poses)} vehicles")
        out = []
        for i, (fwd, yaw_rate) in enumerate(commands):
            pose = self._poses[i]
            fwd = max(-self.max_speed, min(self.max_speed, float(fwd)))
            yaw_rate = max(-self.max_yaw, min(self.max_yaw, float(yaw_rate)))
            if self.lookup is not None:
                dist, reading = self._step_table(i, pose, fwd, yaw_rate)
            else:
                dist, reading = self._step_linear(i, pose, fwd, yaw_rate), 1.0
            speed = math.copysign(dist / self.dt_s, fwd) if fwd else 0.0
            half = 0.5 * yaw_rate * TRACK_GAUGE_M
            commanded = max(abs(fwd - half), abs(fwd + half)) > self.immobilisation.command_mps
            moving = max(abs(speed), abs(self._w[i]) * 0.5 * TRACK_GAUGE_M)  # a pivot moves
            stuck = self._stuck[i].update(
                self.dt_s, commanded, moving, pose, 1.0 if fwd >= 0 else -1.0
            )
            st = self._state(pose, speed, stuck, reading)
            if self.lookup is not None and self._slip[i]:
                st = replace(st, slip_left=self._slip[i], slip_right=self._slip[i])
            out.append(st)
        return out

    def _step_linear(self, i: int, pose: list[float], fwd: float, yaw_rate: float) -> float:
        h = self.dt_s / self.substeps
        theta_max = self.analysis.slope_max_deg
        dist = 0.0
        for _ in range(self.substeps):
            x, y, yaw = pose
            r, c = self._rc(x, y) or (0, 0)
            theta = min(float(self.analysis.slope_deg[r, c]), theta_max)
            soil = self._soil if self._soil is not None and self._soil.soft[r, c] else None
            if soil is not None:
                theta = min(soil.equivalent_grade_deg(r, c, theta), theta_max)
            v_lim = self.max_speed * (1.0 - self.slope_factor * theta / theta_max)
            w = yaw_rate
            if soil is not None and soil.bogged(r, c):
                v_lim, w = 0.0, 0.0  # the tracks spin in place: it neither moves nor turns
            self._w[i] = w
            v = max(-v_lim, min(v_lim, fwd))
            yaw = (yaw + w * h + math.pi) % (2 * math.pi) - math.pi
            nx, ny = x + v * h * math.cos(yaw), y + v * h * math.sin(yaw)
            nx, ny = self._wall(x, y, nx, ny)
            dist += math.hypot(nx - x, ny - y)
            pose[:] = [nx, ny, yaw]
        return dist

    def _soil_mobility(self) -> SoilMobility:
        """The twin's soil calibration (the shipped vehicle's, loaded on first use)."""
        if self._soil_twin is None:
            from mjtestbed.physics.soil_mobility import cached_soil_mobility

            self._soil_twin = cached_soil_mobility()
        return self._soil_twin

    def _wall(self, x: float, y: float, nx: float, ny: float) -> tuple[float, float]:
        """The end of a move that meets a wall: slide along it if one axis is free."""
        if self._free(nx, ny):
            return nx, ny
        if abs(nx - x) >= abs(ny - y):
            order = ((nx, y), (x, ny))
        else:
            order = ((x, ny), (nx, y))
        return next((p for p in order if self._free(*p)), (x, y))

    def _step_table(
        self, i: int, pose: list[float], fwd: float, yaw_rate: float
    ) -> tuple[float, float]:
        lk = self.lookup
        assert lk is not None
        h = self.dt_s / self.substeps
        dist = 0.0
        reading = 1.0
        sign = 1.0 if fwd >= 0.0 else -1.0
        for _ in range(self.substeps):
            x, y, yaw = pose
            r, c = self._rc(x, y) or (0, 0)
            gx, gy = float(self._gx[r, c]), float(self._gy[r, c])
            soft = self._soil is not None and self._soil.soft[r, c]
            bogged = soft and self._soil.bogged(r, c)
            # Skid steering: the hull turns at the table's share of the commanded yaw rate
            # (a dead band below ~0.2 rad/s), reached with its rise time; bogged, not at all.
            w_target, w_rise = lk.yaw(fwd, yaw_rate)
            w_target = 0.0 if bogged else w_target * self._yaw_scale
            speed_factor = None  # the twin's soil calibration, on a soft cell that carries it
            if soft and not bogged:
                twin, share = self._soil_mobility(), self._soil.excess_share(r, c)
                speed_factor = twin.speed_factor(share, fwd)
                w_target *= twin.yaw_factor(share, fwd, yaw_rate)
            w = self._w[i]
            w += (w_target - w) * (1.0 - math.exp(-h * 2.302585 / max(w_rise, h)))
            self._w[i] = w
            yaw = (yaw + w * h + math.pi) % (2 * math.pi) - math.pi
            ch, sh = math.cos(yaw), math.sin(yaw)
            along = gx * ch + gy * sh  # rise per metre along the heading
            across = -gx * sh + gy * ch  # rise per metre to the left
            grade = math.degrees(math.atan(sign * along))
            side = math.degrees(math.atan(abs(across))) * self._side_scale
            if soft:
                grade = self._soil.equivalent_grade_deg(r, c, grade)
            if fwd != 0.0:
                w = lk.weights(grade, side, fwd)
                target = abs(fwd) * lk.interp(lk._ratio, w)
                rise = max(lk.interp(lk._rise, w), h)
                drift = lk.interp(lk._drift, w)
                reading = lk.interp(lk._reading, w) * self._reading_scale
                self._slip[i] = min(1.0, max(0.0, lk.interp(lk._slip, w)))
                if bogged:  # the tracks spin in place: no ground speed, no drift
                    target, drift, self._slip[i] = 0.0, 0.0, 1.0
                elif speed_factor is not None:
                    target *= speed_factor
            else:
                target, rise, drift = 0.0, lk.interp(lk._rise, lk.weights(0.0, 0.0, 1.0)), 0.0
                self._slip[i] = 0.0
            # First-order lag toward the table's steady speed (90 % after the rise time).
            v = self._v[i]
            v += (target - v) * (1.0 - math.exp(-h * 2.302585 / rise))
            self._v[i] = v
            dx, dy = sign * v * h * ch, sign * v * h * sh
            if drift > 0.0:
                # down-slope, across the heading: against the side slope's rise to the left
                s = -1.0 if across > 0.0 else 1.0
                dx += s * drift * h * -sh
                dy += s * drift * h * ch
            nx, ny = self._wall(x, y, x + dx, y + dy)
            dist += math.hypot(nx - x, ny - y)
            pose[:] = [nx, ny, yaw]
        return dist, reading

    def close(self) -> None:
        self._poses = []
