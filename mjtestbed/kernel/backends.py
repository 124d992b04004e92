"""Physics backends for the kernel: the ``PhysicsBackend`` protocol, its state, and ``kinematic``.

Both backends take one ``(forward_mps, yaw_rate_rps)`` command per vehicle per tick and return
one :class:`VehicleState` per vehicle, with the telemetry field names of the physics
``VehicleTelemetry`` and the wire ``TelemetryPacket``. ``mujoco`` (the reference) lives in
:mod:`mjtestbed.kernel.mujoco_backend`; ``kinematic`` is a 2-D unicycle over the same terrain:
speed limited by slope, NO_GO impassable (the paper's "digital twin"), every vehicle stepped in
one call of a compiled kernel (:mod:`mjtestbed.kernel._kinematic`).
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from mjtestbed.enums import TerrainClass
from mjtestbed.errors import ConfigError, PhysicsError
from mjtestbed.kernel import _kinematic as _k
from mjtestbed.kernel._kinematic import quat_from_ypr as quat_from_ypr  # re-exported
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

    The kinematic kernel's :func:`~mjtestbed.kernel._kinematic.cell` and
    :func:`~mjtestbed.kernel._kinematic.elevation` are :meth:`rc` and :meth:`elevation` in
    compiled form, the same arithmetic (``tests/kernel/test_kinematic_kernel.py`` compares
    them): change both or neither.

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

    The vehicles live in arrays, and :meth:`step` advances all of them in one call of a
    compiled kernel (:mod:`mjtestbed.kernel._kinematic`: numba, cached on disk, no
    fast-math), which gives the states of the per-vehicle Python it replaced bit for bit
    (``tests/kernel/test_kinematic_states_fixture.py``). The soil calibration is loaded with
    the first soil-aware analysis (table model).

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
            :mod:`mjtestbed.physics.soil_mobility`); read by the table model on soft soil only.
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
        self._terrain_base = (
            _readonly(self._gx if self.lookup is not None else self._dzdx),
            _readonly(self._gy if self.lookup is not None else self._dzdy),
            _readonly(self.grid.elev),
        )
        self._table = _table_arrays(self.lookup)
        self._soil_twin = soil_mobility
        self._twin = _NO_TWIN
        self._ip = np.zeros(_k.N_IP, np.int64)
        self._fp = np.zeros(_k.N_FP, np.float64)
        self._ip[[_k.SUBSTEPS, _k.ROWS, _k.COLS]] = self.substeps, self.grid.rows, self.grid.cols
        self._ip[_k.TABLE] = self.lookup is not None
        fp = self._fp
        fp[_k.DT], fp[_k.H] = self.dt_s, self.dt_s / self.substeps
        fp[_k.MAX_SPEED], fp[_k.MAX_YAW] = self.max_speed, self.max_yaw
        fp[_k.SLOPE_FACTOR] = self.slope_factor
        if self.lookup is not None:
            fp[_k.SIDE_SCALE], fp[_k.YAW_SCALE] = self._side_scale, self._yaw_scale
            fp[_k.READING_SCALE] = self._reading_scale
        fp[_k.X0], fp[_k.Y0] = self.grid.x0, self.grid.y0
        fp[_k.DX], fp[_k.DY] = self.grid.dx, self.grid.dy
        rule = immobilisation
        fp[_k.STUCK_SPEED], fp[_k.STUCK_TIME] = rule.speed_mps, rule.time_s
        fp[_k.COMMAND_MPS], fp[_k.PROGRESS_M] = rule.command_mps, rule.progress_m
        fp[_k.PROGRESS_WINDOW] = rule.progress_window_s
        fp[_k.PROGRESS_INTERVAL] = rule.progress_window_s / rule.progress_samples
        fp[_k.GAUGE] = TRACK_GAUGE_M
        self._set_analysis(analysis)
        self._vehicles = _vehicle_arrays(0, rule.progress_samples)
        self._out = np.zeros((0, _k.N_OUT))
        self._immobilised = np.zeros(0, bool)

    def update_soil(self, analysis: TerrainAnalysis) -> None:
        """Drive on the soil of ``analysis`` from the next step: a new soil-aware analysis of
        the same terrain (rain reclassified it), or a slope-only one (no soil).

        Raises:
            ConfigError: ``analysis`` is of another terrain (its shape differs).
        """
        check_same_terrain(analysis, self.analysis.shape)
        self._set_analysis(analysis)

    def _set_analysis(self, analysis: TerrainAnalysis) -> None:
        """Read the soil, slope, θ_max and (linear model) the NO_GO walls of ``analysis``."""
        soil = soil_traction(analysis)
        self.analysis = analysis
        self.grid.classes = analysis.classes
        if self.lookup is None:
            self._blocked = analysis.classes == TerrainClass.NO_GO
        self._soil = soil
        slope = _readonly(analysis.slope_deg)
        self._terrain = (*self._terrain_base, slope, _readonly(self._blocked))
        self._fp[_k.THETA_MAX] = analysis.slope_max_deg
        self._ip[_k.SOIL] = soil is not None
        if soil is None:
            self._soil_arrays = _NO_SOIL
            return
        self._soil_arrays = tuple(
            _readonly(a) for a in (soil.soft, soil.rci, soil.pull, soil.extra_resistance)
        )
        self._fp[[_k.VCI1, _k.FIRM_EXCESS, _k.FIRM_LIMIT]] = (
            soil.vci1,
            soil.firm_excess,
            soil.firm_limit_deg,
        )
        if self.lookup is not None and self._twin is _NO_TWIN:
            twin = self._soil_twin
            if twin is None:  # the shipped vehicle's calibration, loaded on first soil
                from mjtestbed.physics.soil_mobility import cached_soil_mobility

                twin = self._soil_twin = cached_soil_mobility()
            self._twin = tuple(
                _readonly(a)
                for a in (
                    twin.shares,
                    twin.commands,
                    twin.turn_speeds,
                    twin.yaw_commands,
                    twin.speed,
                    twin.yaw,
                )
            )

    # protocol ---------------------------------------------------------------------------
    def reset(self, spawns: Sequence[Pose2D]) -> list[VehicleState]:
        """Place one vehicle per spawn pose at rest on the surface; return their states.

        Raises:
            PhysicsError: a spawn is off the map.
        """
        poses = []
        for x, y, yaw in spawns:
            if self.grid.rc(x, y) is None:
                raise PhysicsError(
                    f"spawn ({x:.1f}, {y:.1f}) is outside the map {self.hm.extent_m}"
                )
            poses.append((float(x), float(y), float(yaw)))
        n = len(poses)
        self._vehicles = _vehicle_arrays(n, self.immobilisation.progress_samples)
        self._vehicles[0][:] = np.array(poses, np.float64).reshape(n, 3)
        self._out = np.zeros((n, _k.N_OUT))
        self._immobilised = np.zeros(n, bool)
        self._check(_k.states(self._vehicles[0], self._terrain, self._ip, self._fp, self._out))
        return _vehicle_states(self._out, self._immobilised)

    def step(self, commands: Sequence[DriveCommand]) -> list[VehicleState]:
        """Advance one control tick (``dt_s``, with sub-steps) under one command per vehicle
        (clamped to the top speed and yaw rate): every vehicle in one call of the kernel.

        Raises:
            PhysicsError: not one command per vehicle.
        """
        n = len(self._out)
        if len(commands) != n:
            raise PhysicsError(f"got {len(commands)} commands for {n} vehicles")
        cmds = np.array(commands, np.float64, order="C").reshape(n, 2)
        self._check(
            _k.step(
                cmds,
                self._vehicles,
                self._terrain,
                self._soil_arrays,
                self._table,
                self._twin,
                self._ip,
                self._fp,
                self._out,
                self._immobilised,
            )
        )
        return _vehicle_states(self._out, self._immobilised)

    def _check(self, off_map: int) -> None:
        """Raise PhysicsError when the kernel says vehicle ``off_map`` (not -1) left the map."""
        if off_map >= 0:
            x, y, _ = self._vehicles[0][off_map].tolist()
            raise PhysicsError(f"vehicle at ({x:.1f}, {y:.1f}) left the map {self.hm.extent_m}")

    def close(self) -> None:
        """Forget the vehicles (a later :meth:`reset` places new ones)."""
        self._vehicles = _vehicle_arrays(0, self.immobilisation.progress_samples)
        self._out = np.zeros((0, _k.N_OUT))
        self._immobilised = np.zeros(0, bool)


def _readonly(a: np.ndarray) -> np.ndarray:
    """A C-ordered, read-only view of ``a`` (a copy only where it is not C-ordered): the
    kernel is compiled for one layout and one flag of each argument, not one per caller."""
    view = np.ascontiguousarray(a).view()
    view.flags.writeable = False
    return view


def _vehicle_arrays(n: int, samples: int) -> tuple[np.ndarray, ...]:
    """The kernel's per-vehicle state at rest: ``(pose, dyn, timers, counters, last, inc)``
    (see :func:`mjtestbed.kernel._kinematic.step`)."""
    f = np.zeros
    return f((n, 3)), f((n, 3)), f((n, 3)), f((n, 4), np.int64), f((n, 3)), f((n, samples))


_NO_SOIL = tuple(_readonly(np.zeros((1, 1), t)) for t in (bool, float, float, float))
"""The kernel's soil arrays on slope-only terrain (never read)."""
_NO_TWIN = tuple(_readonly(np.zeros((1,) * d)) for d in (1, 1, 1, 1, 2, 3))
"""The kernel's soil calibration before any soil (never read)."""


def _table_arrays(lookup: Any) -> tuple[np.ndarray, ...]:
    """The mobility table as the kernel reads it (placeholders for the linear model)."""
    if lookup is None:
        return tuple(_readonly(np.zeros((1,) * d)) for d in (1, 1, 1, 3, 3, 3, 3, 3, 1, 1, 2, 2))
    lk = lookup
    arrays = (
        lk.g,
        lk.s,
        lk.c,
        lk._ratio,
        lk._rise,
        lk._drift,
        lk._reading,
        lk._slip,
        lk.tv,
        lk.tw,
        lk._yaw,
        lk._yaw_rise,
    )
    return tuple(_readonly(a) for a in arrays)


_new = object.__new__
_set = object.__setattr__


STATE_ROWS = ("x", "y", "z", "qw", "qx", "qy", "qz", "vx", "vy", "vz", "speed", "slope")
"""The columns of :func:`state_rows`: a vehicle's position, quaternion (w, x, y, z), velocity,
speed and slope, in this order (the first of the kinematic kernel's state rows)."""


class VehicleStates(list):
    """A backend's states of one tick (a list of :class:`VehicleState`), with ``rows``: the same
    numbers as the ``(n, >= 12)`` float array of :data:`STATE_ROWS` when the backend has them
    (None: :func:`state_rows` makes them)."""

    rows: np.ndarray | None = None


def state_rows(states: Sequence[VehicleState]) -> np.ndarray:
    """The ``(n, 12)`` float rows (:data:`STATE_ROWS`) of ``states``: their ``rows`` when they
    carry them, else gathered from each."""
    rows = getattr(states, "rows", None)
    if rows is not None:
        return rows
    out = np.empty((len(states), len(STATE_ROWS)))
    for i, st in enumerate(states):
        out[i, 0:3], out[i, 3:7], out[i, 7:10] = st.position_m, st.quat_wxyz, st.velocity_mps
        out[i, 10], out[i, 11] = st.speed_mps, st.slope_deg
    return out


def _vehicle_states(out: np.ndarray, immobilised: np.ndarray) -> VehicleStates:
    """The kernel's state rows as :class:`VehicleState` objects (built without the frozen
    dataclass' ``__init__``, a third of the cost: the same fields, the same Python floats),
    carrying a copy of the rows."""
    states = VehicleStates()
    states.rows = out.copy()
    for (x, y, z, qw, qx, qy, qz, vx, vy, vz, speed, slope, pitch, roll, slip), stuck in zip(
        out.tolist(), immobilised.tolist(), strict=True
    ):
        s = _new(VehicleState)
        _set(
            s,
            "__dict__",
            {
                "position_m": (x, y, z),
                "quat_wxyz": (qw, qx, qy, qz),
                "velocity_mps": (vx, vy, vz),
                "speed_mps": speed,
                "slope_deg": slope,
                "pitch_deg": pitch,
                "roll_deg": roll,
                "slip_left": slip,
                "slip_right": slip,
                "hull_collision_count": 0,
                "hull_max_force_n": 0.0,
                "wheel_contacts": 0,
                "immobilised": stuck,
            },
        )
        states.append(s)
    return states
