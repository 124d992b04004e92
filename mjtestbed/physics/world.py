"""The physics world: one MuJoCo model and data for a Heightmap and N tracked vehicles."""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from mjtestbed.errors import PhysicsError
from mjtestbed.physics.config import PhysicsConfig, VehicleConfig
from mjtestbed.physics.paging import HeightfieldPager
from mjtestbed.physics.scene import Scene, TerrainField, build_scene
from mjtestbed.physics.telemetry import VehicleTelemetry
from mjtestbed.physics.vehicle import TrackedVehicle, slip_ratio
from mjtestbed.terrain import analysis
from mjtestbed.terrain.heightmap import Heightmap

log = logging.getLogger(__name__)

_ROLE_HULL = 1
_ROLE_WHEEL = 2


@dataclass(frozen=True)
class Spawn:
    """Where a vehicle starts: world (x, y) in metres and heading in radians CCW from east."""

    x_m: float
    y_m: float
    heading_rad: float = 0.0


SpawnLike = Spawn | tuple[float, float] | tuple[float, float, float]


def _as_spawn(s: SpawnLike) -> Spawn:
    if isinstance(s, Spawn):
        return s
    vals = tuple(float(v) for v in s)
    if len(vals) not in (2, 3):
        raise PhysicsError(f"spawn {s!r} must be (x_m, y_m) or (x_m, y_m, heading_rad)")
    return Spawn(*vals)


def slope_field_deg(hm: Heightmap) -> np.ndarray:
    """Slope in degrees, ``(rows, cols)`` float32, row 0 north, as the terrain analysis computes
    it (central differences, one-sided at the edges; paper eq. 1-3): the NO_GO criterion."""
    return np.asarray(analysis.slope_deg(hm, "central"), np.float32)


class PhysicsWorld:
    """MuJoCo model and data for a terrain and several tracked vehicles.

    Deterministic: the same heightmap, spawns, configs and command sequence give bitwise
    identical states (single-threaded MuJoCo, no randomness). Time advances only in whole
    physics sub-steps of ``timestep_s``; a 10 Hz control loop calls ``advance(0.1)``
    (20 sub-steps at the default 5 ms); :meth:`step` takes a sub-step count.

    Args:
        heightmap: the terrain (row 0 north, world ENU metres).
        spawns: one ``Spawn`` or ``(x_m, y_m[, heading_rad])`` per vehicle.
        vehicle: vehicle config shared by all vehicles (μ = tan θ_max also on the terrain).
        config: physics settings (timestep, solver, resampling, settle time).
        settle: simulate ``config.settle_time_s`` with tracks braked after placing the vehicles,
            then reset the clock to 0.
        pager: a paged hfield over an AO of any size (``heightmap`` is then its
            ``initial_field``); the window follows the vehicles (:mod:`.paging`).

    Raises:
        PhysicsError: for a spawn outside the map or on nodata, or a bad scene.
    """

    def __init__(
        self,
        heightmap: Heightmap | TerrainField,
        spawns: Sequence[SpawnLike],
        *,
        vehicle: VehicleConfig | None = None,
        config: PhysicsConfig | None = None,
        settle: bool = True,
        pager: HeightfieldPager | None = None,
    ) -> None:
        self.vehicle_config = vehicle or VehicleConfig()
        self.pager = pager
        self.config = config or PhysicsConfig()
        spawn_list = [_as_spawn(s) for s in spawns]
        self.scene: Scene = build_scene(
            heightmap, len(spawn_list), vehicle=self.vehicle_config, config=self.config
        )
        self.terrain: TerrainField = self.scene.terrain
        root = self.scene.root
        self.model = mujoco.MjModel.from_xml_string(root.to_xml_string(), root.get_assets())
        hf = self.model.hfield_adr[0]
        self.model.hfield_data[hf : hf + self.terrain.hfield_data.size] = (
            self.terrain.hfield_data.ravel()
        )
        if pager is not None:
            pager.attach(self.model)
        self.data = mujoco.MjData(self.model)
        self.vehicles: list[TrackedVehicle] = [
            TrackedVehicle(self.model, self.data, i, name, self.vehicle_config)
            for i, name in enumerate(self.scene.vehicle_names)
        ]
        # Slope of the source map (before any physics resampling): the NO_GO criterion itself.
        self._slope_deg = slope_field_deg(self.terrain.source_heightmap)
        ngeom = self.model.ngeom
        self._geom_vehicle = np.full(ngeom, -1, np.int64)
        self._geom_role = np.zeros(ngeom, np.int64)
        for v in self.vehicles:
            self._geom_vehicle[v.hull_geom_id] = v.vehicle_id
            self._geom_role[v.hull_geom_id] = _ROLE_HULL
            for ids in v.wheel_geom_ids.values():
                self._geom_vehicle[ids] = v.vehicle_id
                # Road wheels count as wheel contacts; the raised sprocket and idler do not.
                self._geom_role[ids[1:-1]] = _ROLE_WHEEL
        self._vehicle_joints = [self._joints_of(v) for v in self.vehicles]
        self._warnings_seen: dict[str, int] = {}
        mujoco.mj_forward(self.model, self.data)
        for i, s in enumerate(spawn_list):
            self.place(i, s)
        mujoco.mj_forward(self.model, self.data)
        if settle:
            self.settle()
            self.data.time = 0.0

    # construction helpers -----------------------------------------------------------------
    def _joints_of(self, v: TrackedVehicle) -> np.ndarray:
        body_root = self.model.body_rootid[self.model.jnt_bodyid]
        return np.flatnonzero(body_root == v.root_body_id)

    # properties ---------------------------------------------------------------------------
    @property
    def timestep_s(self) -> float:
        """Physics sub-step in seconds."""
        return float(self.model.opt.timestep)

    @property
    def time_s(self) -> float:
        """Simulation time in seconds."""
        return float(self.data.time)

    @property
    def n_vehicles(self) -> int:
        """Number of vehicles in the scene."""
        return len(self.vehicles)

    @property
    def heightmap(self) -> Heightmap:
        """The heightmap the physics uses (resampled when asked)."""
        return self.terrain.heightmap

    def vehicle(self, vehicle_id: int) -> TrackedVehicle:
        """The handle of one vehicle.

        Raises:
            PhysicsError: for an unknown id.
        """
        if not 0 <= vehicle_id < len(self.vehicles):
            raise PhysicsError(f"vehicle_id={vehicle_id} is outside [0, {len(self.vehicles) - 1}]")
        return self.vehicles[vehicle_id]

    # spawning -----------------------------------------------------------------------------
    def footprint_radius_m(self) -> float:
        """Half-diagonal of the hull box in metres (spawn margin from the map edge)."""
        v = self.vehicles[0] if self.vehicles else None
        if v is None:
            return 0.0
        sx, sy, _ = self.model.geom_size[v.hull_geom_id]
        return float(math.hypot(sx, sy))

    def place(self, vehicle_id: int, spawn: SpawnLike) -> None:
        """Put a vehicle at rest on the surface at ``(x, y, heading)``, aligned with the ground.

        Its suspension, wheels and command are reset; nothing is simulated (call
        :meth:`settle`).

        Raises:
            PhysicsError: if the footprint leaves the map or touches nodata.
        """
        v = self.vehicle(vehicle_id)
        s = _as_spawn(spawn)
        hm = self.terrain.heightmap
        if not (math.isfinite(s.x_m) and math.isfinite(s.y_m) and math.isfinite(s.heading_rad)):
            raise PhysicsError(f"{v.name}: spawn {s} has a non-finite value")
        margin = self.footprint_radius_m()
        if not self.terrain.contains(s.x_m, s.y_m, margin):
            x0, y0, x1, y1 = hm.extent_m
            raise PhysicsError(
                f"{v.name}: spawn x_m={s.x_m:.3f}, y_m={s.y_m:.3f} is outside the map extent "
                f"x [{x0:.3f}, {x1:.3f}], y [{y0:.3f}, {y1:.3f}] less the vehicle footprint "
                f"{margin:.2f} m"
            )
        c, sn = math.cos(s.heading_rad), math.sin(s.heading_rad)
        yaw = np.array([[c, -sn, 0.0], [sn, c, 0.0], [0.0, 0.0, 1.0]])
        sx, sy, sz = self.model.geom_size[v.hull_geom_id]
        hull_z0 = float(self.model.geom_pos[v.hull_geom_id][2] - sz)
        gx, gy = np.meshgrid(np.linspace(-sx, sx, 5), np.linspace(-sy, sy, 3))
        footprint = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, hull_z0)])
        pts = yaw @ footprint.T
        if np.any(hm.nodata_at(s.x_m + pts[0], s.y_m + pts[1])):
            raise PhysicsError(
                f"{v.name}: spawn x_m={s.x_m:.3f}, y_m={s.y_m:.3f} lies on nodata (impassable)"
            )
        wheels = v.road_wheel_pos_hull
        wxy = (yaw @ wheels.T)[:2]
        ground = self.terrain.height_at(s.x_m + wxy[0], s.y_m + wxy[1])
        # Fit the ground plane under the road wheels, in yaw-aligned coordinates.
        a = np.column_stack([np.ones(len(wheels)), wheels[:, 0], wheels[:, 1]])
        _, bx, by = np.linalg.lstsq(a, ground, rcond=None)[0]
        fwd = np.array([1.0, 0.0, bx]) / math.hypot(1.0, bx)
        up = np.array([-bx, -by, 1.0]) / math.sqrt(1.0 + bx * bx + by * by)
        left = np.cross(up, fwd)
        rot = yaw @ np.column_stack([fwd, left, up])
        r = v.wheel_radius_m
        clearance = self.config.spawn_clearance_m
        wp = rot @ wheels.T
        g_w = self.terrain.height_at(s.x_m + wp[0], s.y_m + wp[1])
        z_need = g_w + r / up[2] + clearance - wp[2]
        hp = rot @ footprint.T
        g_h = self.terrain.height_at(s.x_m + hp[0], s.y_m + hp[1])
        z_need = np.concatenate([z_need, g_h + clearance - hp[2]])
        z0 = float(z_need.max())
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, rot.ravel())
        qpos, qvel = self.data.qpos, self.data.qvel
        for j in self._vehicle_joints[vehicle_id]:
            qa, da = self.model.jnt_qposadr[j], self.model.jnt_dofadr[j]
            if self.model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
                qpos[qa : qa + 3] = (s.x_m, s.y_m, z0)
                qpos[qa + 3 : qa + 7] = quat
                qvel[da : da + 6] = 0.0
            else:
                qpos[qa] = self.model.qpos0[qa]
                qvel[da] = 0.0
        v.stop()
        v._reset_immobile()

    def respawn(self, vehicle_id: int, spawn: SpawnLike, settle: bool = True) -> None:
        """Place a vehicle again and (by default) settle the world.

        Settling simulates the whole world for ``settle_time_s`` with every track braked.
        """
        self.place(vehicle_id, spawn)
        mujoco.mj_forward(self.model, self.data)
        if settle:
            self.settle()

    def settle(self, time_s: float | None = None) -> None:
        """Simulate ``time_s`` (default ``settle_time_s``) with all tracks braked (command 0)."""
        time_s = self.config.settle_time_s if time_s is None else time_s
        for v in self.vehicles:
            v.stop()
        n = round(time_s / self.timestep_s)
        if n > 0:
            self.step(n)
        for v in self.vehicles:
            v._reset_immobile()

    # commands -----------------------------------------------------------------------------
    def set_tracks(self, vehicle_id: int, left_mps: float, right_mps: float) -> None:
        """Command one vehicle's left and right track speeds (m/s)."""
        self.vehicle(vehicle_id).set_tracks(left_mps, right_mps)

    def set_twist(self, vehicle_id: int, speed_mps: float, yaw_rate_radps: float) -> None:
        """Command one vehicle's forward speed (m/s) and yaw rate (rad/s, CCW positive)."""
        self.vehicle(vehicle_id).set_twist(speed_mps, yaw_rate_radps)

    def stop_all(self) -> None:
        """Command every vehicle's tracks to zero (they brake)."""
        for v in self.vehicles:
            v.stop()

    # stepping -----------------------------------------------------------------------------
    def step(self, n_substeps: int = 1) -> None:
        """Advance ``n_substeps`` physics steps of ``timestep_s``.

        Raises:
            PhysicsError: for ``n_substeps`` below 1.
        """
        if n_substeps < 1:
            raise PhysicsError(f"n_substeps={n_substeps} is below 1")
        if self.pager is None:
            mujoco.mj_step(self.model, self.data, nstep=int(n_substeps))
        else:
            self._step_paged(int(n_substeps))
        dt = n_substeps * self.timestep_s
        for v in self.vehicles:
            v._update_immobile(dt)
        counts = self._warning_counts()
        if counts != self._warnings_seen:
            new = {k: n for k, n in counts.items() if n > self._warnings_seen.get(k, 0)}
            log.warning("MuJoCo warnings at t=%.3f s: %s", self.time_s, new)
            self._warnings_seen = counts

    def _step_paged(self, n_substeps: int) -> None:
        """Sub-steps in chunks of ``pager.check_every_s``, moving the hfield window between."""
        pager = self.pager
        assert pager is not None
        chunk = max(1, round(pager.check_every_s / self.timestep_s))
        hulls = [v.hull_body_id for v in self.vehicles]
        while n_substeps > 0:
            k = min(chunk, n_substeps)
            mujoco.mj_step(self.model, self.data, nstep=k)
            n_substeps -= k
            if pager.update(self.model, self.data.xpos[hulls, :2], self.time_s):
                self.terrain = self.scene.terrain = pager.field  # type: ignore[assignment]

    def advance(self, dt_s: float) -> int:
        """Advance ``dt_s`` seconds (a whole number of sub-steps) and return the sub-steps.

        Raises:
            PhysicsError: if ``dt_s`` is not a positive multiple of ``timestep_s``.
        """
        n = round(dt_s / self.timestep_s)
        if n < 1 or abs(n * self.timestep_s - dt_s) > 1e-9 * max(1.0, dt_s):
            raise PhysicsError(
                f"dt_s={dt_s!r} is not a positive multiple of timestep_s={self.timestep_s}"
            )
        self.step(n)
        return n

    # diagnostics --------------------------------------------------------------------------
    def _warning_counts(self) -> dict[str, int]:
        return {
            mujoco.mjtWarning(i).name: int(self.data.warning[i].number)
            for i in range(len(self.data.warning))
            if self.data.warning[i].number
        }

    def warnings(self) -> dict[str, int]:
        """MuJoCo warning counts since the data was made (empty when all is well)."""
        return self._warning_counts()

    def state(self) -> np.ndarray:
        """The full physics state (time, qpos, qvel, act, ctrl...) as a float64 vector."""
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        out = np.empty(mujoco.mj_stateSize(self.model, spec))
        mujoco.mj_getState(self.model, self.data, out, spec)
        return out

    def slope_at(self, x: float, y: float) -> float:
        """Terrain slope (degrees) of the nearest source-heightmap sample; 0 outside the map."""
        hm = self.terrain.source_heightmap
        if not bool(hm.contains(x, y)):
            return 0.0
        r, c = hm.xy_to_rc(x, y)
        rows, cols = hm.shape
        return float(
            self._slope_deg[
                int(np.clip(np.rint(r), 0, rows - 1)), int(np.clip(np.rint(c), 0, cols - 1))
            ]
        )

    # telemetry ----------------------------------------------------------------------------
    def telemetry(self) -> list[VehicleTelemetry]:
        """Telemetry of every vehicle now, in vehicle order."""
        m, d = self.model, self.data
        ncon = d.ncon
        hull_hits: list[list[tuple[int, float]]] = [[] for _ in self.vehicles]
        wheel_sets: list[set[int]] = [set() for _ in self.vehicles]
        if ncon:
            geoms = np.asarray(d.contact.geom[:ncon])
            active = np.asarray(d.contact.efc_address[:ncon]) >= 0
            veh = self._geom_vehicle[geoms]
            role = self._geom_role[geoms]
            f6 = np.empty(6)
            for k in np.flatnonzero(active & (veh >= 0).any(axis=1)):
                for side in (0, 1):
                    vid = veh[k, side]
                    if vid < 0:
                        continue
                    if role[k, side] == _ROLE_HULL:
                        mujoco.mj_contactForce(m, d, int(k), f6)
                        hull_hits[vid].append((int(geoms[k, 1 - side]), float(f6[0])))
                    elif role[k, side] == _ROLE_WHEEL:
                        wheel_sets[vid].add(int(geoms[k, side]))
        return [
            self._telemetry_of(v, hull_hits[v.vehicle_id], len(wheel_sets[v.vehicle_id]))
            for v in self.vehicles
        ]

    def _telemetry_of(
        self, v: TrackedVehicle, hull_hits: list[tuple[int, float]], n_wheels: int
    ) -> VehicleTelemetry:
        m, d = self.model, self.data
        b = v.hull_body_id
        pos = d.xpos[b]
        rot = d.xmat[b].reshape(3, 3)
        lin = d.qvel[v.dof_adr : v.dof_adr + 3]
        vt_l, vt_r = v.track_speeds_mps()
        vg_l, vg_r = v.side_ground_speeds_mps()
        cmd_l, cmd_r = v.command_mps
        names = sorted(
            {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom_{g}" for g, _ in hull_hits}
        )
        return VehicleTelemetry(
            vehicle_id=v.vehicle_id,
            sim_time_s=float(d.time),
            position_m=(float(pos[0]), float(pos[1]), float(pos[2])),
            quat_wxyz=tuple(float(q) for q in d.xquat[b]),  # type: ignore[arg-type]
            velocity_mps=(float(lin[0]), float(lin[1]), float(lin[2])),
            speed_mps=float(np.linalg.norm(lin)),
            slope_deg=self.slope_at(float(pos[0]), float(pos[1])),
            pitch_deg=math.degrees(math.asin(float(np.clip(rot[2, 0], -1.0, 1.0)))),
            roll_deg=math.degrees(math.atan2(float(rot[2, 1]), float(rot[2, 2]))),
            heading_rad=math.atan2(float(rot[1, 0]), float(rot[0, 0])),
            track_speed_left_mps=vt_l,
            track_speed_right_mps=vt_r,
            slip_left=slip_ratio(vt_l, vg_l),
            slip_right=slip_ratio(vt_r, vg_r),
            hull_collision_count=len(hull_hits),
            hull_max_force_n=max((f for _, f in hull_hits), default=0.0),
            hull_collision_geoms=tuple(names),
            wheel_contacts=n_wheels,
            immobilised=v.immobilised,
            tipped_over=v.tipped_over(),
            commanded_left_mps=cmd_l,
            commanded_right_mps=cmd_r,
        )
