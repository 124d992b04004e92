"""The supply-run tick for a batch of episodes at once (vectorised over worlds).

:class:`BatchKernel` runs ``W`` episodes, one lead vehicle each, as the serial
:class:`~mjtestbed.kernel.kernel.EnvironmentLogicKernel` runs one: the same tick order (events,
commands, physics, telemetry, fuel, services, outcome), the same rules and the same random
streams. Per tick everything is an array operation over the worlds: the built-in planners'
pure pursuit, the speed cap of the constraints, the burn ``C_e = R_base·v·(1+θ/30)`` (+ idle,
leak) from each world's own speed and slope, deliveries, status, the resupply trials (each
world draws from its own service stream, pre-drawn in blocks, so world ``w``'s ``n``-th trial
uses the same number as the serial kernel's ``n``-th), and the outcome checks. Python runs per
world only at reset (scenario, route plan) and on the rare ticks a scripted event is due.

Supported: one entity (no convoy), the built-in SUTs (greedy, risk_aware, direct), scripted
events, complete observation. Anything else is refused with a one-line error.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from mjtestbed.batch.physics import BatchTelemetry, WarpWorld, hull_yaw, ticks_substeps
from mjtestbed.enums import EpisodeOutcome, OperationalStatus, ServiceOutcome
from mjtestbed.errors import ConfigError
from mjtestbed.kernel.config import EpisodeConfig
from mjtestbed.kernel.episode import EpisodeSummary, ServiceCounts
from mjtestbed.kernel.kernel import mission_context_for, scripted_due, scripted_timeline
from mjtestbed.kernel.mujoco_backend import MujocoBackend
from mjtestbed.kernel.scenario import Scenario, build_scenario
from mjtestbed.logistics import ConstraintManager
from mjtestbed.logistics.constraints import ConstraintConfig
from mjtestbed.logistics.energy import MAX_SLOPE_DEG, get_profile
from mjtestbed.logistics.triggers import EnvironmentConditions, TriggerManager
from mjtestbed.sut.planners import SUTS, default_request_pct

# Status codes (the order of LogisticsManager._STATUS_CODE).
DISABLED, RESUPPLYING, CRITICAL, NOMINAL = 0, 1, 2, 3
_STATUS = {
    DISABLED: OperationalStatus.DISABLED,
    RESUPPLYING: OperationalStatus.RESUPPLYING,
    CRITICAL: OperationalStatus.CRITICAL,
    NOMINAL: OperationalStatus.NOMINAL,
}
# Outcome codes; -1 while running.
_OUTCOMES = (
    EpisodeOutcome.COMPLETED,
    EpisodeOutcome.STARVED,
    EpisodeOutcome.IMMOBILIZED,
    EpisodeOutcome.TIMEOUT,
)
COMPLETED, STARVED, IMMOBILIZED, TIMEOUT = range(4)
_NO_TICK = np.iinfo(np.int64).max
_DRAW_BLOCK = 32


class BatchPhysics(Protocol):
    """What the batch kernel needs from a physics batch (one vehicle per world)."""

    name: str

    def reset(self, spawns: np.ndarray) -> BatchTelemetry:
        """Place world ``w``'s vehicle at ``spawns[w] = (x, y, heading)``; return telemetry."""

    def step(self, forward_mps: np.ndarray, yaw_rate_rps: np.ndarray) -> BatchTelemetry:
        """Advance one control tick under one command per world."""


class WarpBatchPhysics:
    """The worlds on MuJoCo Warp (:class:`WarpWorld`), each on its own scenario's map.

    Args:
        scenarios: one per world (worlds whose maps are the same object share an hfield).
        template: the ``mujoco`` backend settings (vehicle, physics, command limits).
        device: ``cpu``, ``cuda`` or None.
    """

    name = "warp"

    def __init__(
        self, scenarios: Sequence[Scenario], template: MujocoBackend, device: str | None = None
    ) -> None:
        self.template = template
        self.dt_s = template.dt_s
        maps, index, seen = [], [], {}
        for sc in scenarios:
            key = id(sc.heightmap)
            if key not in seen:
                seen[key] = len(maps)
                maps.append(sc.heightmap)
            index.append(seen[key])
        self.maps, self.map_index = maps, np.asarray(index)
        self.device = device
        self.world: WarpWorld | None = None
        self._k = 0

    def reset(self, spawns: np.ndarray) -> BatchTelemetry:
        t = self.template
        self.world = WarpWorld(
            self.maps,
            spawns,
            map_index=self.map_index,
            vehicle=t.vehicle,
            config=t.physics,
            device=self.device,
        )
        self._k = 0
        return self.world.telemetry()

    def step(self, forward_mps: np.ndarray, yaw_rate_rps: np.ndarray) -> BatchTelemetry:
        world = self.world
        assert world is not None
        t = self.template
        world.set_twist(
            np.clip(forward_mps, -t.max_speed, t.max_speed),
            np.clip(yaw_rate_rps, -t.max_yaw, t.max_yaw),
        )
        n = ticks_substeps(self._k, self.dt_s, world.timestep_s)
        self._k += 1
        if n > 0:
            world.step(n)
        return world.telemetry()


class KinematicBatchPhysics:
    """The serial kinematic backend once per world (a reference for the vectorised kernel).

    Python per world per tick: this exists to check :class:`BatchKernel` against the serial
    kernel on the same motion, not for speed.
    """

    name = "kinematic"

    def __init__(self, configs: Sequence[EpisodeConfig], scenarios: Sequence[Scenario]) -> None:
        from mjtestbed.kernel.kernel import EnvironmentLogicKernel

        # The serial kernel's own factory builds each backend (mobility model, immobilisation).
        self.backends = [
            EnvironmentLogicKernel(cfg, 0, scenario=sc, backend="kinematic").backend
            for cfg, sc in zip(configs, scenarios, strict=True)
        ]

    @staticmethod
    def _telemetry(states) -> BatchTelemetry:
        def arr(name, dtype=np.float64):
            return np.array([getattr(s, name) for s in states], dtype)

        pos = arr("position_m")
        return BatchTelemetry(
            position_m=pos,
            quat_wxyz=arr("quat_wxyz"),
            velocity_mps=arr("velocity_mps"),
            speed_mps=arr("speed_mps"),
            slope_deg=arr("slope_deg"),
            pitch_deg=arr("pitch_deg"),
            roll_deg=arr("roll_deg"),
            heading_rad=np.array([s.yaw_rad for s in states]),
            track_speed_left_mps=np.zeros(len(states)),
            track_speed_right_mps=np.zeros(len(states)),
            slip_left=arr("slip_left"),
            slip_right=arr("slip_right"),
            hull_collision_count=arr("hull_collision_count", np.int64),
            hull_max_force_n=arr("hull_max_force_n"),
            wheel_contacts=arr("wheel_contacts", np.int64),
            immobilised=arr("immobilised", bool),
            tipped_over=np.zeros(len(states), bool),
        )

    def reset(self, spawns: np.ndarray) -> BatchTelemetry:
        return self._telemetry(
            [b.reset([tuple(s)])[0] for b, s in zip(self.backends, spawns, strict=True)]
        )

    def step(self, forward_mps: np.ndarray, yaw_rate_rps: np.ndarray) -> BatchTelemetry:
        return self._telemetry(
            [
                b.step([(float(f), float(w))])[0]
                for b, f, w in zip(self.backends, forward_mps, yaw_rate_rps, strict=True)
            ]
        )


class BatchPurePursuit:
    """:class:`~mjtestbed.sut.planning.PurePursuit` for ``W`` routes at once.

    Args:
        routes: one ``(n_w, 2)`` world (x, y) polyline per world.
        max_speed_mps, max_yaw_rate_rps, goal_radius_m: ``(W,)`` arrays or scalars.
        halt_while_waiting_pct: ``(W,)`` fuel below which a world waiting on a delivery
            stops (NaN: never), the risk-aware planner's rule.
    """

    WINDOW = 60
    LOOKAHEAD_M = 4.0
    YAW_GAIN = 2.0

    def __init__(self, routes, max_speed_mps, max_yaw_rate_rps, goal_radius_m) -> None:
        w = len(routes)
        self.n = np.array([len(r) for r in routes], np.int64)
        length = int(self.n.max())
        self.pts = np.zeros((w, length, 2))
        self.s = np.full((w, length), np.inf)
        for i, r in enumerate(routes):
            r = np.asarray(r, np.float64)
            self.pts[i, : len(r)] = r
            self.pts[i, len(r) :] = r[-1]
            seg = np.hypot(*np.diff(r, axis=0).T) if len(r) > 1 else np.zeros(0)
            self.s[i, : len(r)] = np.concatenate([[0.0], np.cumsum(seg)])
        self.goal = self.pts[np.arange(w), self.n - 1]
        self.max_speed = np.broadcast_to(np.asarray(max_speed_mps, np.float64), (w,))
        self.max_yaw = np.broadcast_to(np.asarray(max_yaw_rate_rps, np.float64), (w,))
        self.goal_radius = np.broadcast_to(np.asarray(goal_radius_m, np.float64), (w,))
        self.idx = np.zeros(w, np.int64)
        self._rows = np.arange(w)

    def command(self, x, y, yaw, mask) -> tuple[np.ndarray, np.ndarray]:
        """``(forward_mps, yaw_rate_rps)`` per world; only worlds in ``mask`` advance."""
        rows = self._rows
        win = self.idx[:, None] + np.arange(self.WINDOW)
        valid = win < self.n[:, None]
        winc = np.minimum(win, self.n[:, None] - 1)
        px, py = self.pts[rows[:, None], winc, 0], self.pts[rows[:, None], winc, 1]
        d2 = (px - x[:, None]) ** 2 + (py - y[:, None]) ** 2
        d2 = np.where(valid, d2, np.inf)
        self.idx = np.where(mask, self.idx + np.argmin(d2, axis=1), self.idx)
        s_target = self.s[rows, self.idx] + self.LOOKAHEAD_M
        j = np.minimum((self.s < s_target[:, None]).sum(axis=1), self.n - 1)
        tx, ty = self.pts[rows, j, 0], self.pts[rows, j, 1]
        gx, gy = self.goal[:, 0], self.goal[:, 1]
        err = (np.arctan2(ty - y, tx - x) - yaw + math.pi) % (2.0 * math.pi) - math.pi
        yaw_rate = np.maximum(-self.max_yaw, np.minimum(self.max_yaw, self.YAW_GAIN * err))
        dist_goal = np.sqrt((gx - x) * (gx - x) + (gy - y) * (gy - y))
        speed = self.max_speed * np.maximum(0.0, np.cos(err)) ** 2
        speed = np.where(np.abs(err) > math.radians(35), 0.0, speed)
        speed = np.minimum(
            speed, self.max_speed * np.maximum(0.25, dist_goal / (3.0 * self.goal_radius))
        )
        return speed, yaw_rate


@dataclass
class _Scripted:
    """One world's scripted events and the managers they act on (touched only on due ticks)."""

    events: list = field(default_factory=list)
    pos: int = 0


def _check_config(cfg: EpisodeConfig) -> None:
    if cfg.entities != 1:
        raise ConfigError(
            f"entities={cfg.entities}: the batch kernel runs one vehicle per episode (no convoy)"
        )
    if cfg.sensing.partial_observability:
        raise ConfigError("sensing.partial_observability=true is not supported by the batch kernel")
    if cfg.sut not in SUTS:
        raise ConfigError(
            f"sut={cfg.sut!r}: the batch kernel drives the built-in SUTs {list(SUTS)}"
        )


class BatchKernel:
    """``W`` supply-run episodes ticked together.

    Args:
        configs: one episode config per world (or one for all); they must agree on the
            physics (tick, vehicle, terrain physics settings) but may differ in logistics,
            constraints, events, SUT and mission.
        seeds: one episode seed per world.
        physics: ``"warp"`` (MuJoCo Warp), ``"kinematic"`` (the serial kinematic backend per
            world: a reference), or a :class:`BatchPhysics`.
        device: the Warp device (``cpu``, ``cuda``, None: cuda when present).
        scenarios: prebuilt scenarios (default: :func:`build_scenario` per world; worlds with
            the same terrain config and seed share one).
    """

    def __init__(
        self,
        configs: EpisodeConfig | Sequence[EpisodeConfig],
        seeds: Sequence[int],
        *,
        physics: str | BatchPhysics = "warp",
        device: str | None = None,
        scenarios: Sequence[Scenario] | None = None,
    ) -> None:
        seeds = [int(s) for s in seeds]
        w = len(seeds)
        if w < 1:
            raise ConfigError("a batch needs at least one episode")
        if isinstance(configs, EpisodeConfig):
            configs = [configs] * w
        configs = list(configs)
        if len(configs) != w:
            raise ConfigError(f"got {len(configs)} configs for {w} seeds")
        for c in configs:
            _check_config(c)
        self.configs, self.seeds, self.nworld = configs, seeds, w
        self.scenarios = list(scenarios) if scenarios is not None else _scenarios(configs, seeds)
        dts = {c.dt_s for c in configs}
        if len(dts) != 1:
            raise ConfigError(f"the batch's episodes have different ticks dt_s={sorted(dts)}")
        self.dt_s = dts.pop()
        if isinstance(physics, str):
            physics = self._make_physics(physics, device)
        self.physics: BatchPhysics = physics
        self._setup()

    # ----------------------------------------------------------------------- set-up
    def _make_physics(self, name: str, device: str | None) -> BatchPhysics:
        if name == "kinematic":
            return KinematicBatchPhysics(self.configs, self.scenarios)
        if name != "warp":
            raise ConfigError(f"physics={name!r} is unknown; choose warp or kinematic")
        templates = [
            MujocoBackend.from_config(c, sc)
            for c, sc in zip(self.configs, self.scenarios, strict=True)
        ]
        t0 = templates[0]
        for t in templates[1:]:
            same = (
                t.vehicle == t0.vehicle
                and t.physics == t0.physics
                and (t.max_speed, t.max_yaw) == (t0.max_speed, t0.max_yaw)
            )
            if not same:
                raise ConfigError("the batch's episodes differ in vehicle or physics settings")
        if any(t.window_posts is not None for t in templates):
            raise ConfigError(
                "a paged (window) heightfield is not supported by the warp backend: "
                "the map must fit one hfield"
            )
        return WarpBatchPhysics(self.scenarios, t0, device=device)

    def _setup(self) -> None:
        cfgs, scs, w = self.configs, self.scenarios, self.nworld
        self.constraints: list[ConstraintManager] = []
        self.triggers: list[TriggerManager] = []
        self._scripted: list[_Scripted] = []
        table_cache: dict[str, ConstraintConfig] = {}
        for c in cfgs:
            if c.constraints is not None:
                ccfg = c.constraints
            else:
                ccfg = table_cache.setdefault("shipped", ConstraintConfig.from_toml())
            cm = ConstraintManager(ccfg)
            if c.logistics.interdiction_rate is not None:
                cm.engage_friction(c.logistics.interdiction_rate)
            env = EnvironmentConditions(
                visibility_m=c.environment.visibility_m, fog_density=c.environment.fog_density
            )
            self.constraints.append(cm)
            self.triggers.append(TriggerManager(constraints=cm, environment=env))
            self._scripted.append(_Scripted(scripted_timeline(c)))
        for tm in self.triggers:
            tm.step(0)
        self._next_event = self._next_event_ticks()
        lcs = [c.logistics.manager_config() for c in cfgs]
        profiles = [get_profile(lc.profile) for lc in lcs]
        self.r_base = np.array([lc.r_base for lc in lcs])
        self.rate_scale = np.array([p.rate_scale for p in profiles])
        self.slope_ref = np.array([p.slope_ref_deg for p in profiles])
        self._soc_rows = [i for i, p in enumerate(profiles) if p.soc_curve]
        self.idle = np.array([lc.idle_burn_pct_per_tick for lc in lcs])
        self.critical = np.array([lc.critical_fuel_pct for lc in lcs])
        self.refill_to = np.array([lc.refill_fuel_pct for lc in lcs])
        self.cooldown_ticks = np.array([lc.denial_cooldown_ticks for lc in lcs], np.int64)
        self.fuel = np.array([lc.initial_fuel_pct for lc in lcs])
        self.max_speed = np.array([c.vehicle.max_speed_mps for c in cfgs])
        self.goal_radius = np.array([c.mission.goal_radius_m for c in cfgs])
        self.max_ticks = np.array([c.mission.max_ticks for c in cfgs], np.int64)
        sut_names = [c.sut for c in cfgs]
        self.request_pct = np.array(
            [
                default_request_pct(n, c.greedy_request_pct, c.risk_aware_request_pct)
                for n, c in zip(sut_names, cfgs, strict=True)
            ]
        )
        self.halt_pct = np.array(
            [
                np.nan if SUTS[n].halt_while_waiting_pct is None else SUTS[n].halt_while_waiting_pct
                for n in sut_names
            ]
        )
        self.sut_names = sut_names
        self.goal = np.array([sc.goal_xy for sc in scs], np.float64)
        ext = np.array([sc.heightmap.extent_m for sc in scs], np.float64)
        self.bounds = ext  # (W, 4): x0, y0, x1, y1
        self._refresh_constraints(np.arange(w))
        # logistics state
        self.pending_due = np.full(w, _NO_TICK, np.int64)
        self.cooldown_until = np.full(w, -1, np.int64)
        self.immob = np.zeros(w, bool)
        self.status = self._status_codes(self.fuel, self.immob)
        # per-world service streams, drawn in blocks
        self._rngs = [np.random.default_rng(sc.streams.service) for sc in scs]
        self._draws = np.stack([g.random(_DRAW_BLOCK) for g in self._rngs])
        self._used = np.zeros(w, np.int64)
        # bookkeeping
        self.tick = 0
        self.outcome = np.full(w, -1, np.int64)
        self.left_map = np.zeros(w, bool)
        self.end_tick = np.zeros(w, np.int64)
        self.arrival_fuel = np.full(w, np.nan)
        self.distance_m = np.zeros(w)
        self.slip_sum = np.zeros(w)
        self.slip_n = np.zeros(w, np.int64)
        self.hull_onsets = np.zeros(w, np.int64)
        self.in_collision = np.zeros(w, bool)
        self.burn_total = np.zeros(w)
        self.refill_total = np.zeros(w)
        self.service_counts = np.zeros((w, 3), np.int64)  # success, denial, latency
        self.service_sequence: list[list[str]] = [[] for _ in range(w)]

    def _refresh_constraints(self, rows: np.ndarray) -> None:
        if not hasattr(self, "leak"):
            w = self.nworld
            self.leak = np.zeros(w)
            self.speed_factor = np.ones(w)
            self.latency = np.zeros(w, np.int64)
            self.p = np.zeros(w)
        for i in rows.tolist():
            cm = self.constraints[i]
            t = cm.table
            self.leak[i] = t.fuel_leak_pct_per_tick
            self.speed_factor[i] = t.speed_limit_factor
            self.latency[i] = t.latency_ticks
            self.p[i] = cm.interdiction_p

    def _status_codes(self, fuel: np.ndarray, immob: np.ndarray) -> np.ndarray:
        pending = getattr(self, "pending_due", np.full(self.nworld, _NO_TICK)) != _NO_TICK
        return np.where(
            fuel <= 0.0,
            DISABLED,
            np.where(
                pending, RESUPPLYING, np.where((fuel < self.critical) | immob, CRITICAL, NOMINAL)
            ),
        )

    def _soc_factor(self, fuel: np.ndarray) -> np.ndarray:
        out = np.ones(self.nworld)
        for i in self._soc_rows:  # rare (hybrid profiles): the profile's own interpolation
            out[i] = get_profile(self.configs[i].logistics.profile).soc_factor(float(fuel[i]))
        return out

    def reset(self) -> BatchTelemetry:
        """Place every world's vehicle, plan every route; the state of tick 0."""
        scs = self.scenarios
        spawns = np.array([(*sc.start_xy, sc.start_yaw_rad) for sc in scs], np.float64)
        tel = self.physics.reset(spawns)
        routes = []
        for c, sc, name in zip(self.configs, scs, self.sut_names, strict=True):
            sut = SUTS[name]()
            # The route depends on the map and the mission only (no seed, no resupply rule).
            ctx = mission_context_for(
                sc, c, entity_id="vehicle-0", request_pct=0.0, critical_fuel_pct=0.0, seed=0
            )
            routes.append(sut.plan(ctx))
        self.pursuit = BatchPurePursuit(
            routes,
            self.max_speed,
            np.array([c.vehicle.max_yaw_rate_rps for c in self.configs]),
            self.goal_radius,
        )
        self.tel = tel
        return tel

    # ----------------------------------------------------------------------- events
    def _next_event_ticks(self) -> np.ndarray:
        return np.array(
            [
                s.events[s.pos][1].tick if s.pos < len(s.events) else _NO_TICK
                for s in self._scripted
            ],
            np.int64,
        )

    def _apply_events(self, k: int) -> None:
        changed = []
        for i in np.flatnonzero(self._next_event <= k).tolist():
            sch = self._scripted[i]
            due, sch.pos = scripted_due(
                sch.events, sch.pos, k, scenario_id=self.configs[i].scenario_id, dt_s=self.dt_s
            )
            if due:
                self.triggers[i].submit(due)
                self.triggers[i].step(k)
                changed.append(i)
        if changed:
            self._refresh_constraints(np.asarray(changed))
        self._next_event = self._next_event_ticks()

    # ----------------------------------------------------------------------- the tick
    @property
    def running(self) -> np.ndarray:
        """(W,) True for worlds whose episode has no outcome yet."""
        return self.outcome < 0

    @property
    def done(self) -> bool:
        """True once every world has an outcome."""
        return not self.running.any()

    def step(self) -> None:
        """Advance every running world one tick (ended worlds hold still with zero command)."""
        if not hasattr(self, "pursuit"):
            self.reset()
        k = self.tick + 1
        run = self.running
        if (self._next_event <= k).any():  # only ticks with an event due touch Python per world
            self._apply_events(k)
        # 2. commands: the SUT observes the state of tick k-1
        tel = self.tel
        x, y = tel.position_m[:, 0], tel.position_m[:, 1]
        observe = run & (self.status != DISABLED)
        speed, yaw_rate = self.pursuit.command(x, y, hull_yaw(tel.quat_wxyz), observe)
        waiting = self.status == RESUPPLYING
        request = observe & (self.fuel < self.request_pct) & ~waiting
        halt = waiting & (self.fuel < np.nan_to_num(self.halt_pct, nan=-np.inf))
        speed = np.where(halt, 0.0, speed)
        yaw_rate = np.where(halt | ~observe, 0.0, yaw_rate)
        speed = np.where(observe, speed, 0.0)
        limit = self.speed_factor * self.max_speed
        fwd = np.maximum(-limit, np.minimum(limit, speed))
        # 3-4. physics and telemetry
        new = self.physics.step(fwd, yaw_rate)
        # 5. fuel (running worlds only; ended worlds are frozen)
        fuel_before = self.fuel.copy()
        live = run & (self.status != DISABLED)
        sp, sl = new.speed_mps, new.slope_deg
        theta = np.abs(sl)
        theta = np.where(theta <= MAX_SLOPE_DEG, theta, MAX_SLOPE_DEG)
        moving = self.r_base * self.rate_scale * np.abs(sp) * (1.0 + theta / self.slope_ref)
        soc_before = self._soc_factor(fuel_before)
        expected = np.where(moving == 0.0, self.idle, self.idle + moving * soc_before) + self.leak
        expected = np.where(live, expected, 0.0)
        delivered = live & (self.pending_due <= k)
        self.fuel = np.where(delivered, np.maximum(self.fuel, self.refill_to), self.fuel)
        self.pending_due = np.where(delivered, _NO_TICK, self.pending_due)
        soc = self._soc_factor(self.fuel) if self._soc_rows else 1.0
        burn = np.where(moving == 0.0, self.idle, self.idle + moving * soc)
        left = self.fuel - burn - self.leak
        self.fuel = np.where(live, np.where(left > 0.0, left, 0.0), self.fuel)
        self.immob = np.where(run, new.immobilised, self.immob)
        self._update_status(run)
        # 6. services
        asked = request & run
        rejected = asked & (
            (self.status == DISABLED)
            | (self.pending_due != _NO_TICK)
            | ((self.cooldown_until >= 0) & (k < self.cooldown_until))
        )
        trial = asked & ~rejected
        if trial.any():
            self._trials(trial, k)
        # accounting as the serial kernel: any SERVICE entry (or a delivery) marks a refill tick
        refill_tick = delivered | trial
        burn_acc = np.where(delivered, expected, np.minimum(expected, fuel_before))
        refill_pct = np.where(
            refill_tick, np.maximum(0.0, self.fuel - (fuel_before - burn_acc)), 0.0
        )
        self.burn_total += np.where(run, burn_acc, 0.0)
        self.refill_total += np.where(run, refill_pct, 0.0)
        # bookkeeping
        step_d = np.hypot(new.position_m[:, 0] - x, new.position_m[:, 1] - y)
        self.distance_m += np.where(run, step_d, 0.0)
        slip = 0.5 * (
            np.minimum(1.0, np.abs(new.slip_left)) + np.minimum(1.0, np.abs(new.slip_right))
        )
        self.slip_sum += np.where(run, slip, 0.0)
        self.slip_n += run
        hit = new.hull_collision_count > 0
        self.hull_onsets += run & hit & ~self.in_collision
        self.in_collision = np.where(run, hit, self.in_collision)
        self.tick = k
        self.tel = _merge(self.tel, new, run)
        self._check_end(run, k)

    def _update_status(self, rows: np.ndarray) -> None:
        new = self._status_codes(self.fuel, self.immob)
        cancel = rows & (new == DISABLED) & (self.pending_due != _NO_TICK)
        self.pending_due = np.where(cancel, _NO_TICK, self.pending_due)
        self.status = np.where(rows, new, self.status)

    def _trials(self, trial: np.ndarray, k: int) -> None:
        rows = np.flatnonzero(trial)
        p = self.p[rows]
        draw = rows[p > 0.0]
        u = np.zeros(rows.size)
        if draw.size:
            short = draw[self._used[draw] >= self._draws.shape[1]]
            if short.size:  # a world used up its block: the next block of its own stream
                more = np.zeros((self.nworld, _DRAW_BLOCK))
                for i in short.tolist():
                    more[i] = self._rngs[i].random(_DRAW_BLOCK)
                self._draws = np.concatenate([self._draws, more], axis=1)
            u_draw = self._draws[draw, self._used[draw]]
            self._used[draw] += 1
            u[p > 0.0] = u_draw
        code = np.where(p == 0.0, 0, np.where(u < 1.0 - p, 0, np.where(u < 1.0 - p / 2.0, 1, 2)))
        ok, deny, late = rows[code == 0], rows[code == 1], rows[code == 2]
        self.fuel[ok] = np.maximum(self.fuel[ok], self.refill_to[ok])
        self.cooldown_until[deny] = k + self.cooldown_ticks[deny]
        self.pending_due[late] = k + self.latency[late]
        np.add.at(self.service_counts, (rows, code), 1)
        names = ("success", "denial", "latency")
        for i, c in zip(rows.tolist(), code.tolist(), strict=True):
            self.service_sequence[i].append(names[c])
        mask = np.zeros(self.nworld, bool)
        mask[rows] = True
        self._update_status(mask)

    def _check_end(self, run: np.ndarray, k: int) -> None:
        pos = self.tel.position_m
        gx, gy = self.goal[:, 0], self.goal[:, 1]
        arrived = np.hypot(gx - pos[:, 0], gy - pos[:, 1]) <= self.goal_radius
        b = self.bounds
        inside = (
            (b[:, 0] <= pos[:, 0])
            & (pos[:, 0] <= b[:, 2])
            & (b[:, 1] <= pos[:, 1])
            & (pos[:, 1] <= b[:, 3])
        )
        out = np.select(
            [arrived, self.status == DISABLED, self.tel.immobilised, ~inside, k >= self.max_ticks],
            [COMPLETED, STARVED, IMMOBILIZED, IMMOBILIZED, TIMEOUT],
            -1,
        )
        ended = run & (out >= 0)
        self.outcome = np.where(ended, out, self.outcome)
        self.end_tick = np.where(ended, k, self.end_tick)
        self.arrival_fuel = np.where(ended & (out == COMPLETED), self.fuel, self.arrival_fuel)
        self.left_map = np.where(
            ended, (out == IMMOBILIZED) & ~inside & ~self.tel.immobilised, self.left_map
        )

    def run(self, progress=None) -> list[EpisodeSummary]:
        """Tick until every world has an outcome; the summaries in world order."""
        if not hasattr(self, "pursuit"):
            self.reset()
        while not self.done:
            self.step()
            if progress is not None:
                progress(self)
        return [self.summary(i) for i in range(self.nworld)]

    # ----------------------------------------------------------------------- results
    def summary(self, i: int) -> EpisodeSummary:
        """World ``i``'s :class:`EpisodeSummary` (as the serial kernel's ``summarise``)."""
        cfg, sc = self.configs[i], self.scenarios[i]
        code = int(self.outcome[i])
        ticks = int(self.end_tick[i]) if code >= 0 else self.tick
        outcome = _OUTCOMES[code] if code >= 0 else EpisodeOutcome.TIMEOUT
        reason = {
            COMPLETED: f"reached the goal at tick {ticks}",
            STARVED: f"fuel exhausted at tick {ticks}",
            IMMOBILIZED: f"left the map at tick {ticks}"
            if self.left_map[i]
            else f"immobilised at tick {ticks}",
            TIMEOUT: f"max_ticks={cfg.mission.max_ticks} reached",
        }.get(code, "stopped")
        s, d, lat = (int(v) for v in self.service_counts[i])
        arrival = float(self.arrival_fuel[i]) if code == COMPLETED else None
        return EpisodeSummary(
            outcome=outcome,
            reason=reason,
            ticks=ticks,
            sim_time_s=ticks * self.dt_s,
            fuel_on_arrival_pct=arrival,
            final_fuel_pct=float(self.fuel[i]),
            distance_m=float(self.distance_m[i]),
            straight_distance_m=sc.straight_distance_m,
            service=ServiceCounts(success=s, denial=d, latency=lat),
            sut_fault=None,
            hull_collisions=int(self.hull_onsets[i]),
            mean_slip=float(self.slip_sum[i] / self.slip_n[i]) if self.slip_n[i] else 0.0,
            burn_total_pct=float(self.burn_total[i]),
            refill_total_pct=float(self.refill_total[i]),
            seed=self.seeds[i],
            config_hash=cfg.config_hash(),
            sut=self.sut_names[i],
            backend=self.physics.name,
            scenario_id=cfg.scenario_id,
            start_xy=sc.start_xy,
            goal_xy=sc.goal_xy,
            terrain_seed=sc.terrain_seed,
        )

    def status_of(self, i: int) -> OperationalStatus:
        """World ``i``'s operational status now."""
        return _STATUS[int(self.status[i])]

    def service_outcomes(self, i: int) -> list[ServiceOutcome]:
        """World ``i``'s resupply trial outcomes in order."""
        return [ServiceOutcome[s.upper()] for s in self.service_sequence[i]]


def _merge(old: BatchTelemetry, new: BatchTelemetry, rows: np.ndarray) -> BatchTelemetry:
    """``new`` for the running worlds, ``old`` (frozen) for those that ended."""
    if rows.all():
        return new
    out = {}
    for name in BatchTelemetry.__dataclass_fields__:
        a, b = getattr(old, name), getattr(new, name)
        mask = rows.reshape((-1,) + (1,) * (b.ndim - 1))
        out[name] = np.where(mask, b, a)
    return BatchTelemetry(**out)


def _scenarios(configs: Sequence[EpisodeConfig], seeds: Sequence[int]) -> list[Scenario]:
    """One scenario per world; the same (terrain, mission, seed) shares one object."""
    cache: dict[tuple[str, int], Scenario] = {}
    out = []
    for c, s in zip(configs, seeds, strict=True):
        key = (
            json.dumps(
                [c.terrain.model_dump(mode="json"), c.mission.model_dump(mode="json")],
                sort_keys=True,
            ),
            s,
        )
        if key not in cache:
            cache[key] = build_scenario(c, s)
        out.append(cache[key])
    return out


def run_batch(
    configs: EpisodeConfig | Sequence[EpisodeConfig],
    seeds: Sequence[int],
    *,
    physics: str = "warp",
    device: str | None = None,
) -> list[dict[str, Any]]:
    """Run a batch of episodes; one summary dict (plus ``service_sequence``) per seed."""
    kernel = BatchKernel(configs, seeds, physics=physics, device=device)
    out = []
    for i, s in enumerate(kernel.run()):
        d = s.to_dict()
        d["service_sequence"] = list(kernel.service_sequence[i])
        out.append(d)
    return out
