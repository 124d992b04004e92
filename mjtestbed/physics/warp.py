"""A batch of worlds on MuJoCo Warp: one tracked vehicle per world, each world on its own map.

Every world holds the vehicle of :mod:`mjtestbed.physics` (``models/tracked_vehicle``, the same
MJCF, friction and actuators) on a terrain heightfield. MuJoCo Warp shares ``hfield_data``
between worlds, but ``geom_dataid`` (which hfield a geom uses) and the geom poses and sizes are
per-world model fields: the batch model holds one hfield asset per distinct map and each
world's terrain geom (and boundary walls) point at its own. So worlds need not share a map;
the cost of a map is its hfield memory (4 bytes a post: a 401 × 401 Experiment-B map is 0.6 MB).

Telemetry comes back as ``(nworld,)`` arrays with the fields and rules of
:class:`~mjtestbed.physics.VehicleTelemetry` (slip per side, hull contacts and their largest
normal force, road wheels in contact, immobilisation by stall, by lack of progress, or by
tipping over), computed for all worlds at once with numpy.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from mjtestbed.errors import PhysicsError
from mjtestbed.physics import PhysicsConfig, PhysicsWorld, Spawn, VehicleConfig
from mjtestbed.physics.vehicle import RESISTANCE_SPEED_MPS
from mjtestbed.physics.warp_device import free_memory_bytes, import_warp, resolve_device
from mjtestbed.terrain.heightmap import Heightmap

_ROLE_HULL = 1
_ROLE_WHEEL = 2
_PER_WORLD_GEOM_FIELDS = ("geom_pos", "geom_size", "geom_aabb", "geom_rbound", "geom_quat")
_PER_WORLD_SOIL_FIELDS = ("geom_friction", "actuator_forcerange")
BYTES_PER_WORLD_FLOOR = 2_000_000
"""Device memory one world of the vehicle scene needs at least (contacts, constraints), bytes."""


@dataclass(frozen=True)
class BatchTelemetry:
    """Telemetry of every world after a step, one row per world (ENU world frame, SI units).

    Attributes mirror :class:`~mjtestbed.physics.VehicleTelemetry`: ``position_m`` (W, 3),
    ``quat_wxyz`` (W, 4), ``velocity_mps`` (W, 3), and (W,) arrays ``speed_mps``,
    ``slope_deg``, ``pitch_deg``, ``roll_deg``, ``heading_rad``, ``track_speed_left_mps``,
    ``track_speed_right_mps``, ``slip_left``, ``slip_right`` (signed, in [-1, 1]),
    ``hull_collision_count``, ``hull_max_force_n``, ``wheel_contacts``, ``immobilised``,
    ``tipped_over``.
    """

    position_m: np.ndarray
    quat_wxyz: np.ndarray
    velocity_mps: np.ndarray
    speed_mps: np.ndarray
    slope_deg: np.ndarray
    pitch_deg: np.ndarray
    roll_deg: np.ndarray
    heading_rad: np.ndarray
    track_speed_left_mps: np.ndarray
    track_speed_right_mps: np.ndarray
    slip_left: np.ndarray
    slip_right: np.ndarray
    hull_collision_count: np.ndarray
    hull_max_force_n: np.ndarray
    wheel_contacts: np.ndarray
    immobilised: np.ndarray
    tipped_over: np.ndarray


def slip_ratios(track_mps: np.ndarray, ground_mps: np.ndarray, eps_mps: float = 0.05):
    """:func:`mjtestbed.physics.slip_ratio` for arrays: (W,) float64 in [-1, 1]."""
    denom = np.maximum(np.abs(track_mps), np.abs(ground_mps))
    safe = np.where(denom < eps_mps, 1.0, denom)
    return np.where(denom < eps_mps, 0.0, np.clip((track_mps - ground_mps) / safe, -1.0, 1.0))


class WarpWorld:
    """``nworld`` worlds of one tracked vehicle each, stepped together on MuJoCo Warp.

    Args:
        maps: the distinct terrains (row 0 north); a single map is shared by every world.
        spawns: ``(nworld, 3)`` world (x, y, heading_rad) of each world's vehicle.
        map_index: ``(nworld,)`` index into ``maps`` of each world (default: all 0).
        vehicle: the vehicle config (as :class:`~mjtestbed.physics.PhysicsWorld`).
        config: physics settings (timestep, solver, cell size, settle time).
        device: ``cpu``, ``cuda`` or None (cuda when present, else cpu with a note).
        settle: simulate ``config.settle_time_s`` with the tracks braked after placing.
        soil: give every world its own track force range, track wheels' friction and hull
            force, for :meth:`set_soil` (each world's soil; off, the model is the paper's).

    Raises:
        PhysicsError: a spawn outside its map or on nodata, or a batch too large for the
            device's memory.
        ConfigError: an unknown device name.
    """

    def __init__(
        self,
        maps: Sequence[Heightmap],
        spawns: np.ndarray | Sequence[Sequence[float]],
        *,
        map_index: np.ndarray | Sequence[int] | None = None,
        vehicle: VehicleConfig | None = None,
        config: PhysicsConfig | None = None,
        device: str | None = None,
        settle: bool = True,
        soil: bool = False,
    ) -> None:
        spawns = np.asarray(spawns, np.float64).reshape(-1, 3)
        self.nworld = n = len(spawns)
        if n < 1:
            raise PhysicsError("nworld=0: a batch needs at least one world")
        if not maps:
            raise PhysicsError("a batch needs at least one map")
        idx = np.zeros(n, np.int64) if map_index is None else np.asarray(map_index, np.int64)
        if idx.shape != (n,) or idx.min() < 0 or idx.max() >= len(maps):
            raise PhysicsError(
                f"map_index must hold {n} values in [0, {len(maps) - 1}], got shape {idx.shape}"
            )
        self.map_index = idx
        self.vehicle_config = vehicle or VehicleConfig()
        self.config = config or PhysicsConfig()
        self.device = resolve_device(device)
        wp, mjw = import_warp()
        self._wp, self._mjw = wp, mjw
        self._check_memory(n)

        # One native world per map: its compiled geometry and the spawn placement (the same
        # code as the CPU backend, so both start from the same pose).
        natives = [
            PhysicsWorld(
                hm,
                [Spawn(*spawns[np.flatnonzero(idx == k)[0]])]
                if (idx == k).any()
                else [Spawn(*_centre(hm))],
                vehicle=self.vehicle_config,
                config=self.config,
                settle=False,
            )
            for k, hm in enumerate(maps)
        ]
        self.native = natives[0]
        self.maps = list(maps)
        self._fields = [w.terrain for w in natives]
        self._slopes = [w._slope_deg for w in natives]
        qpos0 = np.empty((n, natives[0].model.nq))
        for w in range(n):
            nat = natives[idx[w]]
            nat.place(0, Spawn(*spawns[w]))
            qpos0[w] = nat.data.qpos
        self.mjm = self._batch_model(natives)
        mjm = self.mjm
        v = self.native.vehicles[0]
        self.hull_body = v.hull_body_id
        self.root_body = v.root_body_id
        self.dof_adr = v.dof_adr
        self.act_left, self.act_right = v.actuator_ids["left"], v.actuator_ids["right"]
        self.side_y = np.array([v.side_y_m["left"], v.side_y_m["right"]])
        self.track_gauge_m = v.track_gauge_m
        self.max_track_speed = self.vehicle_config.max_track_speed_mps
        self._geom_role = np.zeros(mjm.ngeom, np.int64)
        self._geom_role[v.hull_geom_id] = _ROLE_HULL
        for ids in v.wheel_geom_ids.values():
            self._geom_role[ids[1:-1]] = _ROLE_WHEEL
        self._terrain_geom = 0  # the scene builder adds the hfield geom first
        self._wheel_geoms = np.concatenate([np.asarray(i) for i in v.wheel_geom_ids.values()])
        self.soil = bool(soil)
        if self.soil:
            # The wheels' contacts take the wheels' μ, the soil's where it is soft (the CPU
            # vehicle raises their priority only on soft soil; priority is not per world here,
            # and on firm ground both give the same contact, the wheels' μ being the terrain's).
            mjm.geom_priority[self._wheel_geoms] += 1
        self._firm_friction = np.array(mjm.geom_friction, np.float64)
        self._firm_forcerange = np.array(mjm.actuator_forcerange, np.float64)
        firm = np.full(n, np.nan)
        self._soil_tracks = (firm, firm)  # the force limits and frictions the model holds
        mjd = mujoco.MjData(mjm)
        mjd.qpos[:] = qpos0[0]
        mujoco.mj_forward(mjm, mjd)
        with wp.ScopedDevice(self.device):
            try:
                batch = (
                    {f: n for f in ("geom_dataid", *_PER_WORLD_GEOM_FIELDS)}
                    if len(maps) > 1
                    else {}
                )
                if self.soil:
                    batch |= {f: n for f in _PER_WORLD_SOIL_FIELDS}
                self.m = mjw.put_model(mjm, batch_sizes=batch)
                self.d = mjw.put_data(mjm, mjd, nworld=n)
            except (RuntimeError, MemoryError) as exc:
                raise PhysicsError(
                    f"nworld={n} does not fit on device {self.device!r}: {str(exc).splitlines()[0]}"
                ) from None
            if len(maps) > 1:
                self._set_per_world_geoms(natives)
            self.d.qpos.assign(qpos0)
            self.d.qvel.zero_()
            self.d.ctrl.zero_()
            self._wp.synchronize()
        self._graphs: dict | None = {}
        self._ctrl = np.zeros((n, mjm.nu))
        self._reset_immobile(np.ones(n, bool))
        self.time_s = 0.0
        if settle:
            self.settle()

    # construction -------------------------------------------------------------------------
    def _check_memory(self, n: int) -> None:
        need = n * BYTES_PER_WORLD_FLOOR
        free = free_memory_bytes(self.device)
        if need > free:
            raise PhysicsError(
                f"nworld={n} needs at least {need / 1e9:.1f} GB on device {self.device!r}, which "
                f"has {free / 1e9:.1f} GB free: use a smaller batch"
            )

    def _batch_model(self, natives: list[PhysicsWorld]) -> mujoco.MjModel:
        """The first map's model, plus one hfield asset per further map."""
        if len(natives) == 1:
            return natives[0].model
        root = natives[0].scene.root
        for k, nat in enumerate(natives[1:], start=1):
            rows, cols = nat.terrain.shape
            root.asset.add(
                "hfield",
                name=f"terrain_map_{k}",
                size=list(nat.terrain.hfield_size),
                nrow=rows,
                ncol=cols,
            )
        model = mujoco.MjModel.from_xml_string(root.to_xml_string(), root.get_assets())
        for k, nat in enumerate(natives):
            hid = (
                k
                if k == 0
                else mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_HFIELD, f"terrain_map_{k}")
            )
            adr = model.hfield_adr[hid]
            data = nat.terrain.hfield_data.ravel()
            model.hfield_data[adr : adr + data.size] = data
        return model

    def _set_per_world_geoms(self, natives: list[PhysicsWorld]) -> None:
        idx = self.map_index
        hids = [0] + [
            mujoco.mj_name2id(self.mjm, mujoco.mjtObj.mjOBJ_HFIELD, f"terrain_map_{k}")
            for k in range(1, len(natives))
        ]
        dataid = np.tile(self.mjm.geom_dataid, (self.nworld, 1))
        dataid[:, self._terrain_geom] = np.asarray(hids)[idx]
        self.m.geom_dataid.assign(dataid.astype(np.int32))
        for name in _PER_WORLD_GEOM_FIELDS:
            per_map = np.stack([getattr(nat.model, name) for nat in natives])
            arr = getattr(self.m, name)
            host = arr.numpy()
            arr.assign(per_map[idx].reshape(host.shape).astype(host.dtype))
        # MuJoCo Warp computes the pose of geoms on the world body once, in put_data: set each
        # world's terrain and walls where its own map puts them.
        static = np.flatnonzero(self.mjm.geom_bodyid == 0)
        for name, per_map in (
            ("geom_xpos", np.stack([nat.data.geom_xpos for nat in natives])),
            ("geom_xquat", np.stack([nat.model.geom_quat for nat in natives])),
        ):
            arr = getattr(self.d, name)
            host = arr.numpy()
            host[:, static] = per_map[idx][:, static].reshape(host[:, static].shape)
            arr.assign(host)

    # properties ---------------------------------------------------------------------------
    @property
    def timestep_s(self) -> float:
        """Physics sub-step, s."""
        return float(self.mjm.opt.timestep)

    # commands -----------------------------------------------------------------------------
    def set_twist(self, speed_mps: np.ndarray, yaw_rate_rps: np.ndarray) -> None:
        """Command every world's forward speed and yaw rate, (W,) arrays (skid steering).

        Track speeds ``v ∓ ω·gauge/2`` are clipped to the track speed limit.
        """
        v = np.asarray(speed_mps, np.float64)
        w = np.asarray(yaw_rate_rps, np.float64)
        if v.shape != (self.nworld,) or w.shape != (self.nworld,):
            raise PhysicsError(
                f"commands must be ({self.nworld},) arrays, got {v.shape}, {w.shape}"
            )
        if not (np.isfinite(v).all() and np.isfinite(w).all()):
            raise PhysicsError("commands hold a non-finite value")
        half = 0.5 * w * self.track_gauge_m
        vmax = self.max_track_speed
        self._ctrl[:, self.act_left] = np.clip(v - half, -vmax, vmax)
        self._ctrl[:, self.act_right] = np.clip(v + half, -vmax, vmax)
        self.d.ctrl.assign(self._ctrl)

    def stop_all(self) -> None:
        """Brake every world's tracks (command 0)."""
        self._ctrl[:] = 0.0
        self.d.ctrl.assign(self._ctrl)

    def set_soil(
        self,
        force_limit_n: np.ndarray,
        resistance_n: np.ndarray,
        hold_s: float,
        friction: np.ndarray,
    ) -> None:
        """Every world's soil under its tracks, (W,) arrays, as
        :meth:`~mjtestbed.physics.vehicle.TrackedVehicle.set_soil` for each: the tracks' force
        capped at ``force_limit_n`` (NaN: the firm-ground range), the track wheels' friction
        ``friction`` (NaN: the compiled μ) and a motion resistance ``resistance_n`` on the hull
        against its velocity now, held for ``hold_s`` (falling in proportion below the same
        speed floor).

        Raises:
            PhysicsError: the batch was built without ``soil``, an array is not (W,), or a value
                is negative or infinite.
        """
        if not self.soil:
            raise PhysicsError("set_soil on a batch built without soil=True")
        limit = self._per_world("force_limit_n", force_limit_n)
        resist = self._per_world("resistance_n", resistance_n)
        mu = self._per_world("friction", friction)
        if np.isnan(resist).any():
            raise PhysicsError("set_soil: resistance_n holds NaN")
        with self._wp.ScopedDevice(self.device):
            last_limit, last_mu = self._soil_tracks
            # the tracks' model fields change only when a world's cell changes its soil
            if not np.array_equal(limit, last_limit, equal_nan=True):
                rng = np.repeat(self._firm_forcerange[None], self.nworld, axis=0)
                soft = ~np.isnan(limit)
                for a in (self.act_left, self.act_right):
                    rng[soft, a, 0] = np.maximum(rng[soft, a, 0], -limit[soft])
                    rng[soft, a, 1] = np.minimum(rng[soft, a, 1], limit[soft])
                self.m.actuator_forcerange.assign(rng.astype(np.float32))
            if not np.array_equal(mu, last_mu, equal_nan=True):
                fr = np.repeat(self._firm_friction[None], self.nworld, axis=0)
                wet = ~np.isnan(mu)
                fr[np.ix_(wet, self._wheel_geoms, [0])] = mu[wet, None, None]
                self.m.geom_friction.assign(fr.astype(np.float32))
            self._soil_tracks = (limit, mu)
            vel = self._hull_velocity()
            mass = self.vehicle_config.mass_kg
            floor = np.maximum(RESISTANCE_SPEED_MPS, 2.0 * resist * hold_s / mass)
            scale = resist / np.maximum(np.linalg.norm(vel, axis=1), floor)
            xfrc = np.zeros((self.nworld, self.mjm.nbody, 6))
            xfrc[:, self.hull_body, :3] = -scale[:, None] * vel
            self.d.xfrc_applied.assign(xfrc.astype(np.float32))

    def _per_world(self, name: str, values: np.ndarray) -> np.ndarray:
        """``values`` as a (W,) float64 array of :meth:`set_soil`'s argument ``name``.

        Raises:
            PhysicsError: another shape, or a value that is negative or infinite.
        """
        a = np.array(values, np.float64)
        if a.shape != (self.nworld,):
            raise PhysicsError(f"set_soil: {name} must be a ({self.nworld},) array, got {a.shape}")
        if (np.isinf(a) | (a < 0.0)).any():
            raise PhysicsError(f"set_soil: {name} holds a value that is negative or infinite")
        return a

    @property
    def positions_m(self) -> np.ndarray:
        """(W, 3) every world's hull position after the last step (a copy)."""
        return self._xpos.copy()

    # stepping -----------------------------------------------------------------------------
    def step(self, n_substeps: int = 1) -> None:
        """Advance every world ``n_substeps`` physics steps; updates the immobilisation state."""
        if n_substeps < 1:
            raise PhysicsError(f"n_substeps={n_substeps} is below 1")
        wp = self._wp
        with wp.ScopedDevice(self.device):
            self._advance(int(n_substeps))
            wp.synchronize()
        self.time_s += n_substeps * self.timestep_s
        self._read()
        self._update_immobile(n_substeps * self.timestep_s)

    def _advance(self, n: int) -> None:
        """``n`` MuJoCo Warp steps; on CUDA one captured graph per ``n`` (launch overhead once)."""
        wp, mjw = self._wp, self._mjw
        if self.device.startswith("cuda") and self._graphs is not None:
            graph = self._graphs.get(n)
            if graph is None:
                try:
                    with wp.ScopedCapture() as capture:
                        for _ in range(n):
                            mjw.step(self.m, self.d)
                    graph = self._graphs[n] = capture.graph
                except Exception:  # pragma: no cover - GPU only: fall back to plain launches
                    self._graphs = None
                    return self._advance(n)
            wp.capture_launch(graph)
            return None
        for _ in range(n):
            mjw.step(self.m, self.d)
        return None

    def settle(self) -> None:
        """Simulate ``settle_time_s`` with every track braked, then restart the clock at 0."""
        self.stop_all()
        n = round(self.config.settle_time_s / self.timestep_s)
        if n > 0:
            self.step(n)
        else:
            self._read()
        self._reset_immobile(np.ones(self.nworld, bool))
        self.time_s = 0.0

    # telemetry ----------------------------------------------------------------------------
    def _read(self) -> None:
        d = self.d
        self._xpos = d.xpos.numpy()[:, self.hull_body].astype(np.float64)
        self._xquat = d.xquat.numpy()[:, self.hull_body].astype(np.float64)
        self._xmat = quat_to_mat(self._xquat)
        self._root_xpos = d.xpos.numpy()[:, self.root_body].astype(np.float64)
        self._root_xmat = quat_to_mat(d.xquat.numpy()[:, self.root_body].astype(np.float64))
        self._qvel = d.qvel.numpy()[:, self.dof_adr : self.dof_adr + 6].astype(np.float64)
        self._act_vel = d.actuator_velocity.numpy().astype(np.float64)

    def overflow(self) -> np.ndarray:
        """(W,) MuJoCo Warp overflow bitmask since the batch was built (0: none).

        Bit ``OverflowType.HFIELD`` means a geom met more heightfield prisms than one pair
        holds (50): a hull lying on 0.4 m cells does, and MuJoCo Warp then drops contacts.
        """
        return self.d.overflow.numpy().astype(np.int64)

    def states(self) -> np.ndarray:
        """The qpos of every world, ``(nworld, nq)`` float64 (a reproducibility fingerprint)."""
        return self.d.qpos.numpy().astype(np.float64)

    def _contacts(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per world: hull contact count, largest hull normal force (N), road wheels in contact."""
        n = self.nworld
        count = np.zeros(n, np.int64)
        fmax = np.zeros(n)
        wheels = np.zeros(n, np.int64)
        nacon = int(self.d.nacon.numpy()[0])
        if nacon == 0:
            return count, fmax, wheels
        c = self.d.contact
        # Copy only the live contacts off the device (naconmax rows would be MBs a tick).
        geom = c.geom[:nacon].numpy()
        world = c.worldid[:nacon].numpy()
        adr = c.efc_address[:nacon].numpy()[:, 0]
        active = adr >= 0
        role = self._geom_role[np.clip(geom, 0, None)]
        hull = active & ((role == _ROLE_HULL).any(axis=1))
        if hull.any():
            force = self.d.efc.force.numpy()
            np.add.at(count, world[hull], 1)
            np.maximum.at(fmax, world[hull], force[world[hull], adr[hull]].astype(np.float64))
        wheel_side = active[:, None] & (role == _ROLE_WHEEL)
        k, side = np.nonzero(wheel_side)
        if k.size:
            pairs = np.unique(np.stack([world[k], geom[k, side]], axis=1), axis=0)
            np.add.at(wheels, pairs[:, 0], 1)
        return count, fmax, wheels

    def telemetry(self) -> BatchTelemetry:
        """Every world's telemetry now (after the last :meth:`step`)."""
        rot = self._xmat
        lin = self._qvel[:, :3]
        ang_world = self._angular_velocity()
        v_hull = self._hull_velocity()
        vx_local = np.einsum("wi,wi->w", rot[:, :, 0], v_hull)
        wz_local = np.einsum("wi,wi->w", rot[:, :, 2], ang_world)
        ground_l = vx_local - wz_local * self.side_y[0]
        ground_r = vx_local - wz_local * self.side_y[1]
        track_l = self._act_vel[:, self.act_left]
        track_r = self._act_vel[:, self.act_right]
        count, fmax, wheels = self._contacts()
        tipped = self._tipped()
        return BatchTelemetry(
            position_m=self._xpos.copy(),
            quat_wxyz=self._xquat.copy(),
            velocity_mps=lin.copy(),
            speed_mps=np.sqrt(lin[:, 0] ** 2 + lin[:, 1] ** 2 + lin[:, 2] ** 2),
            slope_deg=self.slope_at(self._xpos[:, 0], self._xpos[:, 1]),
            pitch_deg=np.degrees(np.arcsin(np.clip(rot[:, 2, 0], -1.0, 1.0))),
            roll_deg=np.degrees(np.arctan2(rot[:, 2, 1], rot[:, 2, 2])),
            heading_rad=np.arctan2(rot[:, 1, 0], rot[:, 0, 0]),
            track_speed_left_mps=track_l,
            track_speed_right_mps=track_r,
            slip_left=slip_ratios(track_l, ground_l),
            slip_right=slip_ratios(track_r, ground_r),
            hull_collision_count=count,
            hull_max_force_n=fmax,
            wheel_contacts=wheels,
            immobilised=(self._immobile_s >= self.vehicle_config.immobile_time_s)
            | self._no_progress
            | tipped,
            tipped_over=tipped,
        )

    def _angular_velocity(self) -> np.ndarray:
        """(W, 3) the hull's angular velocity, world frame."""
        return np.einsum("wij,wj->wi", self._root_xmat, self._qvel[:, 3:])

    def _hull_velocity(self) -> np.ndarray:
        """(W, 3) the velocity of the hull origin, world frame (the free joint sits on the root
        frame's origin)."""
        return self._qvel[:, :3] + np.cross(self._angular_velocity(), self._xpos - self._root_xpos)

    def slope_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Slope (deg) of the nearest source-map sample under each world's (x, y); 0 off the map."""
        out = np.zeros(self.nworld)
        for k, field in enumerate(self._fields):
            sel = np.flatnonzero(self.map_index == k)
            if sel.size == 0:
                continue
            hm = field.source_heightmap
            inside = np.asarray(hm.contains(x[sel], y[sel]), bool)
            r, c = hm.xy_to_rc(x[sel], y[sel])
            rows, cols = hm.shape
            ri = np.clip(np.rint(r), 0, rows - 1).astype(np.int64)
            ci = np.clip(np.rint(c), 0, cols - 1).astype(np.int64)
            out[sel] = np.where(inside, self._slopes[k][ri, ci], 0.0)
        return out

    # immobilisation (vehicle.TrackedVehicle's rules, for all worlds at once) --------------
    def _tipped(self) -> np.ndarray:
        tilt = np.degrees(np.arccos(np.clip(self._xmat[:, 2, 2], -1.0, 1.0)))
        return tilt > self.vehicle_config.tip_over_deg

    def _reset_immobile(self, mask: np.ndarray) -> None:
        n, s = self.nworld, self.vehicle_config.immobile_progress_samples
        if not hasattr(self, "_immobile_s"):
            self._immobile_s = np.zeros(n)
            self._commanded_s = np.zeros(n)
            self._sample_clock = np.zeros(n)
            self._progress = np.zeros((n, s))
            self._progress_k = np.zeros(n, np.int64)
            self._filled = np.zeros(n, np.int64)
            self._has_last = np.zeros(n, bool)
            self._last_xy = np.zeros((n, 2))
            self._last_fwd = np.zeros((n, 2))
            self._no_progress = np.zeros(n, bool)
        for a in (self._immobile_s, self._commanded_s, self._sample_clock):
            a[mask] = 0.0
        self._progress[mask] = 0.0
        self._progress_k[mask] = 0
        self._filled[mask] = 0
        self._has_last[mask] = False
        self._no_progress[mask] = False

    def _update_immobile(self, dt: float) -> None:
        cfg = self.vehicle_config
        left, right = self._ctrl[:, self.act_left], self._ctrl[:, self.act_right]
        commanded = np.maximum(np.abs(left), np.abs(right)) > cfg.immobile_command_mps
        lin = self._qvel[:, :3]
        speed = np.sqrt(lin[:, 0] ** 2 + lin[:, 1] ** 2 + lin[:, 2] ** 2)
        turn = np.abs(self._qvel[:, 5]) * (0.5 * self.track_gauge_m)  # a pivot moves its tracks
        self._immobile_s = np.where(
            commanded & (np.maximum(speed, turn) < cfg.immobile_speed_mps),
            self._immobile_s + dt,
            0.0,
        )
        self._commanded_s = np.where(commanded, self._commanded_s + dt, 0.0)
        interval = cfg.immobile_progress_window_s / cfg.immobile_progress_samples
        self._sample_clock += dt
        due = ~self._has_last | (self._sample_clock >= interval - 1e-9)
        self._sample_clock = np.where(
            due, np.maximum(0.0, self._sample_clock - interval), self._sample_clock
        )
        if due.any():
            self._sample_progress(due, left, right)
        self._no_progress &= commanded

    def _sample_progress(self, due: np.ndarray, left: np.ndarray, right: np.ndarray) -> None:
        cfg = self.vehicle_config
        xy = self._xpos[:, :2]
        raw = np.stack([self._xmat[:, 0, 0], self._xmat[:, 1, 0]], axis=1)
        norm = np.hypot(raw[:, 0], raw[:, 1])
        fallback = np.where(self._has_last[:, None], self._last_fwd, np.array([1.0, 0.0]))
        fwd = np.where(
            (norm >= 1e-6)[:, None], raw / np.where(norm < 1e-6, 1.0, norm)[:, None], fallback
        )
        has = due & self._has_last
        if has.any():
            u = fwd + self._last_fwd
            un = np.hypot(u[:, 0], u[:, 1])
            u = np.where((un > 1e-6)[:, None], u / np.where(un > 1e-6, un, 1.0)[:, None], fwd)
            sign = np.where(left + right >= 0.0, 1.0, -1.0)
            inc = sign * np.einsum("wi,wi->w", xy - self._last_xy, u)
            rows = np.flatnonzero(has)
            self._progress[rows, self._progress_k[rows]] = inc[rows]
            s = self._progress.shape[1]
            self._progress_k[rows] = (self._progress_k[rows] + 1) % s
            self._filled[rows] = np.minimum(self._filled[rows] + 1, s)
        self._last_xy[due] = xy[due]
        self._last_fwd[due] = fwd[due]
        self._has_last |= due
        s = self._progress.shape[1]
        verdict = (
            (cfg.immobile_progress_m > 0.0)
            & (self._filled == s)
            & (self._commanded_s >= cfg.immobile_progress_window_s - 1e-9)
            & (self._progress.sum(axis=1) < cfg.immobile_progress_m)
        )
        self._no_progress = np.where(due, verdict, self._no_progress)


def _centre(hm: Heightmap) -> tuple[float, float, float]:
    x0, y0, x1, y1 = hm.extent_m
    return (0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.0)


def ticks_substeps(k: int, dt_s: float, timestep_s: float) -> int:
    """Sub-steps of control tick ``k`` (0-based): tick k ends at round((k+1)·dt/timestep)."""
    return round((k + 1) * dt_s / timestep_s) - round(k * dt_s / timestep_s)


def quat_to_mat(q: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(W, 3, 3)`` of ``(W, 4)`` unit quaternions (w, x, y, z)."""
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=1,
    )


def hull_yaw(quat_wxyz: np.ndarray) -> np.ndarray:
    """Heading about +z of (W, 4) quaternions, rad (0 = east, counter-clockwise)."""
    w, x, y, z = quat_wxyz.T
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


__all__ = [
    "BatchTelemetry",
    "WarpWorld",
    "hull_yaw",
    "quat_to_mat",
    "slip_ratios",
    "ticks_substeps",
]
