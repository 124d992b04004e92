"""The tracked vehicle: its MJCF (from models/tracked_vehicle) and the handle that drives it."""

from __future__ import annotations

import math
from functools import lru_cache
from importlib import resources
from pathlib import Path

import mujoco
import numpy as np
from dm_control import mjcf

from mjtestbed.errors import PhysicsError
from mjtestbed.paths import data_dir
from mjtestbed.physics.config import GRAVITY_MPS2, VehicleConfig

SIDES = ("left", "right")
N_ROAD_WHEELS = 5
"""Sprung road wheels a side; each track also has an unsprung sprocket (front) and idler."""

_XML_HULL_MASS_KG = 9880.0
_XML_HULL_INERTIA = (5230.0, 16000.0, 17700.0)
_XML_SUSP_STIFFNESS = 105000.0
_XML_SUSP_DAMPING = 8500.0
_UNSPRUNG_ON_HULL_KG = 4 * 80.0  # sprockets and idlers ride on the hull, on the springs


def vehicle_xml_path() -> Path:
    """Path of the shipped ``models/tracked_vehicle/vehicle.xml``."""
    return data_dir("models") / "tracked_vehicle" / "vehicle.xml"


@lru_cache(maxsize=1)
def _vehicle_xml_text() -> str:
    path = vehicle_xml_path()
    if path.is_file():
        return path.read_text()
    # Installed wheel: the data folder is a namespace package, whose files() is a
    # MultiplexedPath that does not survive str(); read through importlib.resources instead.
    ref = resources.files("mjtestbed.shipped.models") / "tracked_vehicle" / "vehicle.xml"
    return ref.read_text()


def vehicle_mjcf(config: VehicleConfig | None = None, name: str = "tracked_vehicle"):
    """Load vehicle.xml as a dm_control MJCF model and apply ``config``.

    The config sets friction μ = tan(θ_max) on the wheels and hull, the hull mass and inertia,
    the suspension (scaled with mass so that the static sag stays the XML's) and the track
    actuators' gain, force limit and speed limit.

    Args:
        config: vehicle parameters (defaults: M113-class, θ_max = 30°).
        name: the model name; compiled elements are named ``<name>/hull`` and so on.

    Returns:
        An ``mjcf.RootElement`` ready to attach to an arena (through a frame with a free joint).
    """
    config = config or VehicleConfig()
    model = mjcf.from_xml_string(_vehicle_xml_text())  # self-contained: no includes or files
    model.model = name
    mu = config.friction
    for cls in ("track_wheel", "hull"):
        model.find("default", cls).geom.friction = [mu, 0.005, 0.0001]
    hull = model.find("body", "hull")
    hull.inertial.mass = config.hull_mass_kg
    scale = config.hull_mass_kg / _XML_HULL_MASS_KG
    hull.inertial.diaginertia = [v * scale for v in _XML_HULL_INERTIA]
    susp = model.find("default", "suspension").joint
    k = _XML_SUSP_STIFFNESS * config.mass_scale
    susp.stiffness = k
    susp.damping = _XML_SUSP_DAMPING * config.mass_scale
    sprung_n = (config.hull_mass_kg + _UNSPRUNG_ON_HULL_KG) * GRAVITY_MPS2
    susp.springref = -sprung_n / (2 * N_ROAD_WHEELS * k)  # static load leaves q = 0
    f = config.track_force_limit_n
    v = config.max_track_speed_mps
    for side in SIDES:
        act = model.find("actuator", f"{side}_track")
        act.kv = config.track_kv_ns_per_m
        act.forcerange = [-f, f]
        act.ctrlrange = [-v, v]
    return model


def soil_forces(
    config: VehicleConfig, gradeability_deg: float, extra_resistance: float, slope_deg: float
) -> tuple[float, float]:
    """``(track force limit, hull resistance)`` in N on a soft soil (for
    :meth:`TrackedVehicle.set_soil`).

    The normal load is ``W cos θ`` (``θ = slope_deg``). The two tracks together pull at most
    ``W cos θ (tan(g + margin) + ΔR)`` and the hull meets ``W cos θ ΔR``: net, the soil's pull
    ``tan(g + margin)``, with ``g`` the gradeability on the soil and ``margin`` the traction
    margin that firm ground's friction angle has over θ_max too; 0 where ``g`` is 0 (bogged).
    """
    w = config.mass_kg * GRAVITY_MPS2 * math.cos(math.radians(slope_deg))
    if gradeability_deg <= 0.0:
        return 0.0, w * extra_resistance
    pull = math.tan(math.radians(min(gradeability_deg + config.traction_margin_deg, 89.0)))
    return 0.5 * w * (pull + extra_resistance), w * extra_resistance


def soil_friction(
    config: VehicleConfig, gradeability_deg: float, extra_resistance: float
) -> float | None:
    """The friction coefficient of the track wheels on a soft soil (for
    :meth:`TrackedVehicle.set_soil`): the soil's gross traction ``tan(g + margin) + ΔR``,
    capped at the firm ground's μ; None where ``g`` is 0 (bogged: the tracks pull nothing, and
    the ground keeps its friction).

    Soil fails in shear the same way whichever way the track pushes it (Mohr-Coulomb
    ``τ = c + σ tan φ``; Bekker 1969, Wong 2008 ch. 2), so the shear the tracks can mobilise
    sideways, which resists a skid-steer turn, is bounded by the same strength as the shear
    they mobilise forwards, ``W cos θ (tan(g + margin) + ΔR)`` (:func:`soil_forces`). Without it
    the lateral resistance stayed the rock's μ while the tracks' force fell to the soil's, and
    a vehicle on fat clay at w = 0.9 could not turn (``docs/soil.md``).
    """
    if gradeability_deg <= 0.0:
        return None
    pull = math.tan(math.radians(min(gradeability_deg + config.traction_margin_deg, 89.0)))
    return min(pull + extra_resistance, config.friction)


RESISTANCE_SPEED_MPS = 0.1
"""The least speed below which the soil's motion resistance falls in proportion
(:meth:`TrackedVehicle.set_soil`)."""


class TrackedVehicle:
    """Handle on one vehicle inside a compiled world: commands, state and telemetry inputs.

    Built by :class:`mjtestbed.physics.world.PhysicsWorld`; do not construct directly.

    Attributes:
        vehicle_id: index in the world.
        name: model name (``vehicle_0`` ...).
        config: the vehicle's config.
        wheel_radius_m: road-wheel radius read from the compiled model.
        track_gauge_m: lateral distance between the track centre lines.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        vehicle_id: int,
        name: str,
        config: VehicleConfig,
    ) -> None:
        self.vehicle_id = vehicle_id
        self.name = name
        self.config = config
        self._model = model
        self._data = data

        def _id(obj: mujoco.mjtObj, element: str) -> int:
            i = mujoco.mj_name2id(model, obj, f"{name}/{element}")
            if i < 0:
                raise PhysicsError(f"vehicle model lacks {obj.name} '{name}/{element}'")
            return i

        self.hull_body_id = _id(mujoco.mjtObj.mjOBJ_BODY, "hull")
        self.hull_geom_id = _id(mujoco.mjtObj.mjOBJ_GEOM, "hull")
        wheels = {
            side: [f"{side}_sprocket"]
            + [f"{side}_wheel_{k}" for k in range(1, N_ROAD_WHEELS + 1)]
            + [f"{side}_idler"]
            for side in SIDES
        }
        self.wheel_geom_ids = {
            side: np.array([_id(mujoco.mjtObj.mjOBJ_GEOM, w) for w in wheels[side]])
            for side in SIDES
        }
        self.road_wheel_body_ids = np.array(
            [
                _id(mujoco.mjtObj.mjOBJ_BODY, f"{side}_wheel_{k}")
                for side in SIDES
                for k in range(1, N_ROAD_WHEELS + 1)
            ]
        )
        self.actuator_ids = {
            side: _id(mujoco.mjtObj.mjOBJ_ACTUATOR, f"{side}_track") for side in SIDES
        }
        self._firm_forcerange = {
            side: tuple(float(f) for f in model.actuator_forcerange[a])
            for side, a in self.actuator_ids.items()
        }
        first = self.wheel_geom_ids["left"][0]
        self._firm_friction = float(model.geom_friction[first, 0])
        self._firm_priority = int(model.geom_priority[first])
        self._soil_friction = False
        free = int(model.body_jntadr[model.body_rootid[self.hull_body_id]])
        if free < 0 or model.jnt_type[free] != mujoco.mjtJoint.mjJNT_FREE:
            raise PhysicsError(f"{name} has no free joint on its attachment frame")
        self.root_body_id = int(model.body_rootid[self.hull_body_id])
        self.qpos_adr = int(model.jnt_qposadr[free])
        self.dof_adr = int(model.jnt_dofadr[free])
        self.wheel_radius_m = float(model.geom_size[self.wheel_geom_ids["left"][0], 0])
        y_left = float(model.body_pos[self.road_wheel_body_ids[0], 1])
        y_right = float(model.body_pos[self.road_wheel_body_ids[N_ROAD_WHEELS], 1])
        self.side_y_m = {"left": y_left, "right": y_right}
        self.track_gauge_m = y_left - y_right
        # Road-wheel centres in the hull frame (x, y, z) for placing the vehicle on terrain.
        self.road_wheel_pos_hull = np.array(
            [model.body_pos[b] for b in self.road_wheel_body_ids], dtype=np.float64
        )
        self._reset_immobile()

    # commands -----------------------------------------------------------------------------
    @property
    def max_track_speed_mps(self) -> float:
        """Track speed limit in m/s (the actuators' ctrlrange)."""
        return self.config.max_track_speed_mps

    @property
    def max_yaw_rate_radps(self) -> float:
        """Largest commandable yaw rate in rad/s (tracks at ± the speed limit)."""
        return 2.0 * self.config.max_track_speed_mps / self.track_gauge_m

    def set_tracks(self, left_mps: float, right_mps: float) -> None:
        """Command the left and right track surface speeds in m/s.

        Raises:
            PhysicsError: if a value is not finite or outside ± ``max_track_speed_mps``.
        """
        vmax = self.config.max_track_speed_mps
        for field_name, value in (("left_mps", left_mps), ("right_mps", right_mps)):
            if not math.isfinite(value) or abs(value) > vmax:
                raise PhysicsError(
                    f"{self.name}: {field_name}={value!r} is outside [-{vmax}, {vmax}] m/s"
                )
        self._data.ctrl[self.actuator_ids["left"]] = left_mps
        self._data.ctrl[self.actuator_ids["right"]] = right_mps

    def set_twist(self, speed_mps: float, yaw_rate_radps: float) -> None:
        """Command a forward speed (m/s) and yaw rate (rad/s, counter-clockwise positive).

        Skid steering: track speeds ``v ∓ ω·gauge/2``. The yaw rate the hull achieves is
        lower than commanded where the tracks skid (that is the physics).

        Raises:
            PhysicsError: if a value is not finite, outside its limit, or needs a track
                faster than ``max_track_speed_mps``.
        """
        vmax = self.config.max_track_speed_mps
        wmax = self.max_yaw_rate_radps
        if not math.isfinite(speed_mps) or abs(speed_mps) > vmax:
            raise PhysicsError(
                f"{self.name}: speed_mps={speed_mps!r} is outside [-{vmax}, {vmax}] m/s"
            )
        if not math.isfinite(yaw_rate_radps) or abs(yaw_rate_radps) > wmax:
            raise PhysicsError(
                f"{self.name}: yaw_rate_radps={yaw_rate_radps!r} is outside "
                f"[-{wmax:.4g}, {wmax:.4g}] rad/s"
            )
        half = 0.5 * yaw_rate_radps * self.track_gauge_m
        left, right = speed_mps - half, speed_mps + half
        if max(abs(left), abs(right)) > vmax + 1e-9:
            raise PhysicsError(
                f"{self.name}: speed_mps={speed_mps!r} with yaw_rate_radps={yaw_rate_radps!r} "
                f"needs track speeds ({left:.3g}, {right:.3g}) m/s, outside [-{vmax}, {vmax}] m/s"
            )
        self.set_tracks(float(np.clip(left, -vmax, vmax)), float(np.clip(right, -vmax, vmax)))

    def set_soil(
        self,
        force_limit_n: float | None,
        resistance_n: float = 0.0,
        hold_s: float = 0.0,
        friction: float | None = None,
    ) -> None:
        """The soil under the tracks: each track's force capped at ``force_limit_n`` (None:
        the firm-ground limit; never above it), the track wheels' sliding friction set to
        ``friction`` (:func:`soil_friction`; their contacts then take it over the terrain's μ;
        None: the compiled μ back), and a motion resistance of ``resistance_n`` on the hull
        against its velocity. The resistance is set in ``xfrc_applied`` from the velocity now
        and held for ``hold_s`` (the caller's tick; call it once a tick): below
        ``max(RESISTANCE_SPEED_MPS, 2 · resistance_n · hold_s / m)`` it falls in proportion
        to the speed, so that it stops a vehicle within a tick without reversing it and never
        pushes one at rest.

        Raises:
            PhysicsError: a value that is negative or not finite.
        """
        for name, value in (
            ("force_limit_n", force_limit_n),
            ("resistance_n", resistance_n),
            ("friction", friction),
        ):
            if value is not None and not (math.isfinite(value) and value >= 0.0):
                raise PhysicsError(f"{self.name}: {name}={value!r} must be a finite number >= 0")
        self._set_wheel_friction(friction)
        for side in SIDES:
            lo, hi = self._firm_forcerange[side]
            if force_limit_n is not None:
                lo, hi = max(lo, -force_limit_n), min(hi, force_limit_n)
            self._model.actuator_forcerange[self.actuator_ids[side]] = (lo, hi)
        res = np.zeros(6)
        mujoco.mj_objectVelocity(
            self._model, self._data, mujoco.mjtObj.mjOBJ_BODY, self.hull_body_id, res, 0
        )
        vel = res[3:]  # the hull's linear velocity, world frame
        floor = max(RESISTANCE_SPEED_MPS, 2.0 * resistance_n * hold_s / self.config.mass_kg)
        scale = resistance_n / max(float(np.linalg.norm(vel)), floor)
        self._data.xfrc_applied[self.hull_body_id, :3] = -scale * vel

    def _set_wheel_friction(self, friction: float | None) -> None:
        """The track wheels' sliding friction (None: the compiled μ and priority back).

        A contact takes its parameters from the geom of higher ``priority``, else the larger
        friction of the two (MuJoCo's contact parameter mixing); raising the wheels' priority
        above the terrain's makes their lower, soil-limited μ the contact's.
        """
        if friction is None and not self._soil_friction:
            return
        for ids in self.wheel_geom_ids.values():
            if friction is None:
                self._model.geom_friction[ids, 0] = self._firm_friction
                self._model.geom_priority[ids] = self._firm_priority
            else:
                self._model.geom_friction[ids, 0] = friction
                self._model.geom_priority[ids] = self._firm_priority + 1
        self._soil_friction = friction is not None

    def stop(self) -> None:
        """Command both tracks to zero speed (the velocity actuators then brake)."""
        self.set_tracks(0.0, 0.0)

    @property
    def command_mps(self) -> tuple[float, float]:
        """Current (left, right) track speed commands in m/s."""
        return (
            float(self._data.ctrl[self.actuator_ids["left"]]),
            float(self._data.ctrl[self.actuator_ids["right"]]),
        )

    # state --------------------------------------------------------------------------------
    @property
    def position_m(self) -> np.ndarray:
        """Hull origin in world metres, shape (3,)."""
        return self._data.xpos[self.hull_body_id].copy()

    def track_speeds_mps(self) -> tuple[float, float]:
        """(left, right) track surface speeds in m/s from the actuator (tendon) velocity."""
        v = self._data.actuator_velocity
        return float(v[self.actuator_ids["left"]]), float(v[self.actuator_ids["right"]])

    def side_ground_speeds_mps(self) -> tuple[float, float]:
        """(left, right) forward ground speed of the hull at each track's centre line, m/s."""
        vel = np.empty(6)
        mujoco.mj_objectVelocity(
            self._model, self._data, mujoco.mjtObj.mjOBJ_BODY, self.hull_body_id, vel, 1
        )
        wz, vx = vel[2], vel[3]  # local frame: [angular(3), linear(3)]
        return vx - wz * self.side_y_m["left"], vx - wz * self.side_y_m["right"]

    def tilt_deg(self) -> float:
        """Angle between the hull's up axis and world up, degrees."""
        return math.degrees(math.acos(float(np.clip(self._data.xmat[self.hull_body_id][8], -1, 1))))

    def tipped_over(self) -> bool:
        """True when the hull tilt exceeds ``tip_over_deg``."""
        return self.tilt_deg() > self.config.tip_over_deg

    def _reset_immobile(self) -> None:
        """Clear the stall timer and the progress ring buffer (after a placement or settle)."""
        self._immobile_s = 0.0
        self._commanded_s = 0.0
        self._sample_clock_s = 0.0
        self._progress_inc = np.zeros(self.config.immobile_progress_samples, dtype=np.float64)
        self._progress_k = 0
        self._progress_filled = 0
        self._last_xy: np.ndarray | None = None
        self._last_fwd: np.ndarray | None = None
        self._no_progress = False

    def _hull_forward_xy(self) -> np.ndarray:
        """Unit vector of the hull's forward axis projected on the ground plane, shape (2,)."""
        m = self._data.xmat[self.hull_body_id]
        fwd = np.array([m[0], m[3]], dtype=np.float64)
        norm = float(np.hypot(fwd[0], fwd[1]))
        if norm < 1e-6:  # nose straight up or down: keep the last heading
            return self._last_fwd if self._last_fwd is not None else np.array([1.0, 0.0])
        return fwd / norm

    def _sample_progress(self, left: float, right: float) -> None:
        """Push one forward-progress increment into the ring buffer and re-evaluate it."""
        xy = self._data.xpos[self.hull_body_id][:2].astype(np.float64)
        fwd = self._hull_forward_xy()
        if self._last_xy is not None and self._last_fwd is not None:
            u = fwd + self._last_fwd
            norm = float(np.hypot(u[0], u[1]))
            u = u / norm if norm > 1e-6 else fwd
            sign = 1.0 if left + right >= 0.0 else -1.0
            self._progress_inc[self._progress_k] = sign * float(np.dot(xy - self._last_xy, u))
            self._progress_k = (self._progress_k + 1) % self._progress_inc.size
            self._progress_filled = min(self._progress_filled + 1, self._progress_inc.size)
        self._last_xy, self._last_fwd = xy, fwd
        cfg = self.config
        self._no_progress = (
            cfg.immobile_progress_m > 0.0
            and self._progress_filled == self._progress_inc.size
            and self._commanded_s >= cfg.immobile_progress_window_s - 1e-9
            and float(self._progress_inc.sum()) < cfg.immobile_progress_m
        )

    def _update_immobile(self, dt_s: float) -> None:
        """Advance the stall timer and the progress sampler by ``dt_s`` seconds of sim time.

        Two rules, either of which immobilises: commanded to move yet slower than
        ``immobile_speed_mps`` for ``immobile_time_s`` (slower both in the hull and in the
        tracks' sweep of a turn on the spot, ``|ω|·gauge/2``); or commanded to move for the whole
        ``immobile_progress_window_s`` with less than ``immobile_progress_m`` of forward
        progress (hull displacement along its heading, negative when sliding back). The
        second catches a hull that slides and slews on a slope while its tracks spin.
        Positions are sampled every window / ``immobile_progress_samples`` seconds.
        """
        left, right = self.command_mps
        commanded = max(abs(left), abs(right)) > self.config.immobile_command_mps
        lin = self._data.qvel[self.dof_adr : self.dof_adr + 3]
        speed = math.sqrt(float(lin[0] ** 2 + lin[1] ** 2 + lin[2] ** 2))
        # a hull turning on the spot moves its tracks over the ground: not stalled
        turn = abs(float(self._data.qvel[self.dof_adr + 5])) * 0.5 * self.track_gauge_m
        if commanded and max(speed, turn) < self.config.immobile_speed_mps:
            self._immobile_s += dt_s
        else:
            self._immobile_s = 0.0
        self._commanded_s = self._commanded_s + dt_s if commanded else 0.0
        interval = self.config.immobile_progress_window_s / self.config.immobile_progress_samples
        self._sample_clock_s += dt_s
        if self._last_xy is None or self._sample_clock_s >= interval - 1e-9:
            self._sample_clock_s = max(0.0, self._sample_clock_s - interval)
            self._sample_progress(left, right)
        if not commanded:
            self._no_progress = False

    @property
    def immobilised(self) -> bool:
        """Stalled (slow for ``immobile_time_s``), no progress over the window, or tipped over."""
        return (
            self._immobile_s >= self.config.immobile_time_s
            or self._no_progress
            or self.tipped_over()
        )


def slip_ratio(track_mps: float, ground_mps: float, eps_mps: float = 0.05) -> float:
    """Slip ratio (v_track − v_ground) / max(|v_track|, |v_ground|), clipped to [−1, 1].

    0 for free rolling, 1 for a spinning track on a stalled hull, 0 when both are below
    ``eps_mps`` (standing still).
    """
    denom = max(abs(track_mps), abs(ground_mps))
    if denom < eps_mps:
        return 0.0
    return float(np.clip((track_mps - ground_mps) / denom, -1.0, 1.0))
