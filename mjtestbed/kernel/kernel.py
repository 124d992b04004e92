"""The Environment Logic Kernel: the deterministic tick loop of a supply run.

Each tick ``k`` (1, 2, ...) runs, in this order:

1. **events**: scripted events due at ``k`` and those an external source (ZeroMQ subscriber)
   delivered are submitted to the :class:`TriggerManager`, which applies them in
   ``(tick, event_id)`` order to the :class:`ConstraintManager` and the environment;
2. **commands**: the SUT observes the manifest of tick ``k-1`` and its own telemetry (or an
   external SUT's latest ``SutCommand`` is used); the speed is capped by the constraints;
3. **physics**: the backend advances one control period with its sub-steps;
4. **telemetry**: one :class:`VehicleState` per entity (lead + convoy followers);
5. **fuel**: :class:`LogisticsManager` charges ``C_e = R_base·v·(1+θ/30)`` (+ idle, leak)
   from the simulated speed and the slope under each vehicle;
6. **services**: resupply requests of this tick are adjudicated (paper eq. 6);
7. **manifest**: a validated :class:`~mjtestbed.icd.ScenarioManifest` for tick ``k``.

Tick 0 is the state after :meth:`EnvironmentLogicKernel.reset`. All randomness comes from the
episode seed's ``SeedSequence`` children (terrain, sampling, service, events), so the manifests
of a (config, seed) pair are byte-identical on every run.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mjtestbed.enums import EpisodeOutcome, OperationalStatus, ServiceOutcome
from mjtestbed.errors import ConfigError
from mjtestbed.icd import (
    ActiveConstraints,
    EntityKind,
    EntityState,
    EnvironmentState,
    Event,
    EventPayload,
    ScenarioManifest,
    SutCommand,
    WorldBounds,
)
from mjtestbed.kernel.backends import (
    Immobilisation,
    KinematicBackend,
    PhysicsBackend,
    VehicleState,
)
from mjtestbed.kernel.config import EpisodeConfig
from mjtestbed.kernel.convoy import ConvoyTrail, FleetStates
from mjtestbed.kernel.manifest import entity_columns, fast_manifest, pydantic_manifest
from mjtestbed.kernel.scenario import Scenario, build_scenario
from mjtestbed.logistics import ConstraintManager, LogisticsManager, consumption
from mjtestbed.logistics.constraints import ConstraintConfig
from mjtestbed.logistics.triggers import EnvironmentConditions, TriggerManager
from mjtestbed.sensing import SensorParams, observed_manifest
from mjtestbed.sut.planners import default_request_pct, make_sut
from mjtestbed.sut.protocol import Command, MissionContext, Sut, SutFault, command_from_wire

log = logging.getLogger(__name__)

LEAD_ID = "vehicle-0"
"""Entity id of the SUT's vehicle."""
GOAL_ID = "goal"
"""Entity id of the goal marker in the manifest."""
SCRIPTED_EVENT_ID_BASE = 1 << 40
"""Scripted events get ids from here, so they never collide with an injector's ids."""


def immobilisation_of(v: Any) -> Immobilisation:
    """The immobilisation rule of a kernel ``VehicleConfig`` (the same in both backends)."""
    return Immobilisation(
        speed_mps=v.immobilised_speed_mps,
        time_s=v.immobilised_time_s,
        command_mps=v.immobilised_command_mps,
        progress_m=v.immobilised_progress_m,
        progress_window_s=v.immobilised_progress_window_s,
    )


def follower_id(i: int) -> str:
    """Entity id of convoy entity ``i`` (0 is the lead)."""
    return f"vehicle-{i}"


@dataclass
class TickRecord:
    """What one tick did (kept per tick when ``keep_trace``; the last one always).

    Attributes:
        tick: tick number.
        manifest: the validated manifest of this tick.
        states: telemetry per entity id.
        command: the lead's command.
        burn_pct: fuel charged to the lead this tick (eq. 5 + idle + leak), %.
        refill_pct: fuel delivered to the lead this tick, %.
        services: logistics log entries of this tick (all entities).
        events: trigger records of this tick.
    """

    tick: int
    manifest: ScenarioManifest
    states: dict[str, VehicleState]
    command: Command
    burn_pct: float = 0.0
    refill_pct: float = 0.0
    services: list = field(default_factory=list)
    events: list = field(default_factory=list)


EventSource = Callable[[int], Iterable[Event]]
"""Called once per tick with the tick number; returns events that arrived (may be empty)."""
CommandSource = Callable[[int], Mapping[str, SutCommand]]
"""Called once per tick; returns the latest external ``SutCommand`` per entity id."""


def scripted_timeline(cfg: EpisodeConfig) -> list[tuple[int, Any]]:
    """A config's scripted events as ``(order, event)``, in ``(tick, order)`` order."""
    return sorted(enumerate(cfg.events), key=lambda ie: (ie[1].tick, ie[0]))


def scripted_due(
    timeline: Sequence[tuple[int, Any]], pos: int, tick: int, *, scenario_id: str, dt_s: float
) -> tuple[list[Event], int]:
    """The events of ``timeline`` from ``pos`` that are due by ``tick``, as ICD events (ids
    from :data:`SCRIPTED_EVENT_ID_BASE`), and the position after them."""
    out = []
    while pos < len(timeline) and timeline[pos][1].tick <= tick:
        order, ev = timeline[pos]
        pos += 1
        out.append(
            Event(
                scenario_id=scenario_id,
                tick=ev.tick,
                sim_time_s=ev.tick * dt_s,
                event_id=SCRIPTED_EVENT_ID_BASE + order,
                topic=ev.topic,
                event_type=ev.event_type,
                payload=EventPayload.model_validate(ev.payload, strict=False),
            )
        )
    return out, pos


def mission_context_for(
    sc: Scenario,
    cfg: EpisodeConfig,
    *,
    entity_id: str,
    request_pct: float,
    critical_fuel_pct: float,
    seed: int,
) -> MissionContext:
    """What a SUT is told before the run of ``cfg`` on the scenario ``sc``."""
    return MissionContext(
        heightmap=sc.heightmap,
        slope_deg=sc.analysis.slope_deg,
        classes=sc.analysis.classes,
        start_xy=sc.start_xy,
        goal_xy=sc.goal_xy,
        goal_radius_m=cfg.mission.goal_radius_m,
        slope_max_deg=cfg.terrain.slope_max_deg,
        max_speed_mps=cfg.vehicle.max_speed_mps,
        max_yaw_rate_rps=cfg.vehicle.max_yaw_rate_rps,
        entity_id=entity_id,
        request_pct=request_pct,
        critical_fuel_pct=critical_fuel_pct,
        scenario_id=cfg.scenario_id,
        seed=seed,
        dt_s=cfg.dt_s,
        max_ticks=cfg.mission.max_ticks,
    )


class EnvironmentLogicKernel:
    """Runs one supply-run episode tick by tick.

    Args:
        config: the episode config.
        seed: the episode seed (>= 0).
        sut: a SUT instance or a built-in name; None uses ``config.sut``. Ignored for entities
            an external ``command_source`` commands.
        backend: a :class:`PhysicsBackend` or ``"mujoco"`` / ``"kinematic"``; None uses
            ``config.backend``.
        scenario: a prebuilt scenario (default: :func:`build_scenario` of config and seed).
        event_source: external events (e.g. ``EventSubscriber.poll``), polled every tick.
        command_source: external SUT commands, polled every tick; when it returns a command for
            the lead, that command replaces the built-in SUT's.
        stop_at_outcome: end the episode at its outcome (headless); False keeps ticking with
            the lead stopped (a live SIL session runs for its duration).
        fast_manifest: build each tick's manifest as the :mod:`mjtestbed.icd_fast` struct
            (validated from its wire bytes, kept in :attr:`manifest_bytes`) instead of the
            pydantic model: the same message, several times cheaper (live SIL sessions).
    """

    def __init__(
        self,
        config: EpisodeConfig,
        seed: int,
        *,
        sut: Sut | str | None = None,
        backend: PhysicsBackend | str | None = None,
        scenario: Scenario | None = None,
        event_source: EventSource | None = None,
        command_source: CommandSource | None = None,
        stop_at_outcome: bool = True,
        fast_manifest: bool = False,
    ) -> None:
        self.config = config
        self.fast_manifest = bool(fast_manifest)
        self.manifest_bytes: bytes | None = None
        self.stop_at_outcome = bool(stop_at_outcome)
        self.seed = int(seed)
        self.scenario = scenario if scenario is not None else build_scenario(config, self.seed)
        sc = self.scenario
        self.dt_s = config.dt_s
        sut_name = sut if isinstance(sut, str) else (None if sut is not None else config.sut)
        self.sut: Sut = make_sut(sut_name) if sut_name is not None else sut  # type: ignore[assignment]
        self._bind_sut_name()
        self.backend = self._make_backend(backend)
        sensing = config.sensing
        self.sensor: SensorParams | None = (
            SensorParams(
                sensor_height_m=sensing.sensor_height_m,
                target_height_m=sensing.target_height_m,
                max_range_m=sensing.max_range_m,
            )
            if sensing.partial_observability
            else None
        )
        self.event_source = event_source
        self.command_source = command_source

        ccfg = (
            config.constraints if config.constraints is not None else ConstraintConfig.from_toml()
        )
        self.constraints = ConstraintManager(ccfg)
        if config.logistics.interdiction_rate is not None:
            self.constraints.engage_friction(config.logistics.interdiction_rate)
        self.environment = EnvironmentConditions(
            visibility_m=config.environment.visibility_m,
            fog_density=config.environment.fog_density,
        )
        self.triggers = TriggerManager(constraints=self.constraints, environment=self.environment)
        self.logistics = LogisticsManager(
            config.logistics.manager_config(), self.constraints, rng=sc.streams.service
        )
        self.entity_ids = [follower_id(i) for i in range(config.entities)]
        for eid in self.entity_ids:  # in this order: the kernel reads logistics columns by it
            self.logistics.add_entity(eid)
        self.n_physical = 1 + min(config.physical_followers, config.entities - 1)
        self.physical_ids = self.entity_ids[: self.n_physical]
        self._convoy = self._new_convoy()
        self._spawn_manifest: ScenarioManifest | None = None
        x0, y0, x1, y1 = sc.heightmap.extent_m
        z0, z1 = sc.heightmap.valid_range_m
        self.bounds = WorldBounds(
            x_min_m=float(x0),
            y_min_m=float(y0),
            x_max_m=float(x1),
            y_max_m=float(y1),
            z_min_m=float(z0) - 50.0,
            z_max_m=float(z1) + 50.0,
        )
        gx, gy = sc.goal_xy
        self._goal_entity = EntityState(
            id=GOAL_ID,
            kind=EntityKind.GOAL,
            position_m=(float(gx), float(gy), float(sc.heightmap.elevation_at(gx, gy))),
        )
        self._scripted = scripted_timeline(config)
        self._scripted_pos = 0
        self.tick = 0
        self.manifest: ScenarioManifest | None = None
        self.states: Mapping[str, VehicleState] = {}
        self.outcome: EpisodeOutcome | None = None
        self.outcome_reason = ""
        self.sut_fault: str | None = None
        self.distance_m = 0.0
        self.hull_collisions = 0
        self._slip_sum = 0.0
        self._slip_n = 0
        self._in_collision = False
        self.burn_total_pct = 0.0
        self.refill_total_pct = 0.0
        self.arrival_fuel_pct: float | None = None

    # ------------------------------------------------------------------------------ set-up
    def _bind_sut_name(self) -> None:
        """Take the SUT's name, and the resupply threshold that goes with it."""
        self.sut_name = getattr(self.sut, "name", type(self.sut).__name__)
        # Fuel share below which the lead's SUT asks for resupply, % (the followers use it too).
        self.request_pct = default_request_pct(
            self.sut_name, self.config.greedy_request_pct, self.config.risk_aware_request_pct
        )

    def _make_backend(self, backend: PhysicsBackend | str | None) -> PhysicsBackend:
        if backend is not None and not isinstance(backend, str):
            return backend
        name = backend or self.config.backend
        if name == "kinematic":
            return self._kinematic_backend()
        if name == "mujoco":
            from mjtestbed.kernel.mujoco_backend import MujocoBackend

            return MujocoBackend.from_config(self.config, self.scenario)
        if name == "warp":
            from mjtestbed.kernel.warp_backend import WarpBackend

            return WarpBackend.from_config(self.config, self.scenario)
        raise ConfigError(f"backend={name!r} is unknown; choose mujoco, kinematic or warp")

    def _kinematic_backend(self) -> KinematicBackend:
        """The kinematic backend of the config (its model, table and immobilisation rule)."""
        v = self.config.vehicle
        table = None
        if v.kinematic_model == "table" and v.mobility_table is not None:
            from mjtestbed.physics.mobility import cached_table

            table = cached_table(v.mobility_table)
        return KinematicBackend(
            self.scenario.analysis,
            self.dt_s,
            max_speed_mps=v.max_speed_mps,
            max_yaw_rate_rps=v.max_yaw_rate_rps,
            slope_speed_factor=v.slope_speed_factor,
            model=v.kinematic_model,
            table=table,
            immobilisation=immobilisation_of(v),
        )

    def mission_context(self) -> MissionContext:
        """What the SUT is told before the run."""
        return mission_context_for(
            self.scenario,
            self.config,
            entity_id=LEAD_ID,
            request_pct=self.request_pct,
            critical_fuel_pct=self.logistics.config.critical_fuel_pct,
            seed=self.seed,
        )

    def spawn_poses(self) -> list[tuple[float, float, float]]:
        """``(x, y, heading)`` of the backend's vehicles: the lead, then physical followers."""
        sc = self.scenario
        poses = [(sc.start_xy[0], sc.start_xy[1], sc.start_yaw_rad)]
        if self._convoy is not None:
            poses.extend(self._convoy.slot(i) for i in range(1, self.n_physical))
        return poses

    def _new_convoy(self) -> ConvoyTrail | None:
        """The followers' trail at the start (None without followers)."""
        sc, n = self.scenario, self.config.entities
        if n <= 1:
            return None
        return ConvoyTrail(
            sc.analysis,
            sc.start_xy,
            sc.start_yaw_rad,
            n - 1,
            dt_s=self.dt_s,
            first_kinematic=self.n_physical,
        )

    def spawn_manifest(self) -> ScenarioManifest:
        """Tick 0 from the spawn poses alone, before any physics has run (no state changes).

        The vehicles stand at rest on the terrain surface at :meth:`spawn_poses` (placed as the
        kinematic backend places them), the followers on their initial trail slots; fuel,
        environment and constraints are those of tick 0. An external physics engine learns the
        spawn poses from it: ``mjtestbed sil --physics external`` publishes it until the first
        telemetry arrives. Built on the first call and cached (call it before :meth:`step`).
        """
        if self._spawn_manifest is None:
            placer = self._kinematic_backend()
            states = dict(zip(self.physical_ids, placer.reset(self.spawn_poses()), strict=True))
            placer.close()
            convoy = self._new_convoy()
            if convoy is not None:
                for i, st in enumerate(convoy.followers(), start=self.n_physical):
                    states[follower_id(i)] = st
            self._spawn_manifest = self._build_manifest(states, tick=0, fast=False)
        return self._spawn_manifest

    def _follow_command(self, i: int) -> tuple[float, float]:
        """Drive physical follower ``i`` toward its trail slot (lead speed + a pull ∝ distance)."""
        fid = follower_id(i)
        if self.logistics.status(fid) is OperationalStatus.DISABLED:
            return (0.0, 0.0)
        st = self.states[fid]
        tx, ty, _ = self._convoy.slot(i)  # type: ignore[union-attr]
        x, y = st.position_m[0], st.position_m[1]
        dist = math.hypot(tx - x, ty - y)
        if dist < 1.5:
            return (0.0, 0.0)
        v = self.config.vehicle
        err = (math.atan2(ty - y, tx - x) - st.yaw_rad + math.pi) % (2 * math.pi) - math.pi
        # Feed-forward of the lead's speed plus a pull toward the slot: a small steady lag.
        pull = self.states[LEAD_ID].speed_mps + 0.5 * (dist - 1.0)
        fwd = 0.0 if abs(err) > 1.0 else min(v.max_speed_mps, max(0.0, pull)) * math.cos(err)
        return (fwd, max(-v.max_yaw_rate_rps, min(v.max_yaw_rate_rps, 2.0 * err)))

    def reset(self) -> ScenarioManifest:
        """Place the vehicles, plan the SUT's route and emit the manifest of tick 0.

        A :class:`SutFault` while the SUT connects or plans ends the episode at tick 0 with
        ``SUT_FAULT``.
        """
        physical = self.backend.reset(self.spawn_poses())
        try:
            prepare = getattr(self.sut, "prepare", None)
            if prepare is not None:
                prepare()  # a remote SUT connects here and announces its name
                self._bind_sut_name()
            self.sut.reset(self.mission_context())
        except SutFault as fault:
            self._sut_fault(fault, "before tick 1")
        self.tick = 0
        self.states = self._fleet(physical)
        self.triggers.step(0)
        self.manifest = self._build_manifest()
        return self.manifest

    # ------------------------------------------------------------------------------ events
    def _scripted_due(self, tick: int) -> list[Event]:
        out, self._scripted_pos = scripted_due(
            self._scripted,
            self._scripted_pos,
            tick,
            scenario_id=self.config.scenario_id,
            dt_s=self.dt_s,
        )
        return out

    # ------------------------------------------------------------------------------ the tick
    def step(self) -> TickRecord:
        """Advance one tick; returns what it did. Raises ConfigError once the episode ended."""
        if self.manifest is None:
            self.reset()
        if self.outcome is not None and self.stop_at_outcome:
            raise ConfigError(f"episode already ended at tick {self.tick} ({self.outcome.value})")
        k = self.tick + 1
        # 1. events
        events = self._scripted_due(k)
        if self.event_source is not None:
            events.extend(self.event_source(k))
        if events:
            self.triggers.submit(events)
        trig = self.triggers.step(k)
        # 2. commands
        try:
            cmd = self._steer_to(self._lead_command(k))
        except SutFault as fault:
            self._sut_fault(fault, f"at tick {k}")  # the vehicle stops; the tick runs, then ends
            cmd = Command()
        limit = self.constraints.table.speed_limit_factor * self.config.vehicle.max_speed_mps
        fwd = max(-limit, min(limit, cmd.forward_mps))
        # 3-4. physics and telemetry
        lead_before = self.states[LEAD_ID]
        drive = [(fwd, cmd.yaw_rate_rps)]
        drive.extend(self._follow_command(i) for i in range(1, self.n_physical))
        physical = self.backend.step(drive)
        lead = physical[0]
        if self._convoy is not None:
            self._convoy.update((lead.position_m[0], lead.position_m[1]))
        states = self._fleet(physical, self.states)
        self.states = states
        # 5. fuel
        fuel_before = self.logistics.state(LEAD_ID).fuel_pct
        lead_log = self.logistics.state(LEAD_ID)
        expected_burn = 0.0
        if lead_log.status is not OperationalStatus.DISABLED:
            lc = self.config.logistics
            expected_burn = consumption(
                lc.r_base,
                lead.speed_mps,
                lead.slope_deg,
                lc.profile,
                soc_pct=fuel_before,
                idle_burn=lc.idle_burn_pct_per_tick,
            )
            expected_burn += self.constraints.table.fuel_leak_pct_per_tick
        svc = list(self.logistics.tick_arrays(k, *self._motion(states)))
        # 6. services
        if cmd.request_resupply:
            svc.append(self.logistics.request_service(LEAD_ID, k))
        svc.extend(self._follower_requests(k))
        fuel_after = self.logistics.state(LEAD_ID).fuel_pct
        refill = sum(1 for e in svc if e.entity_id == LEAD_ID and e.kind in ("DELIVERY", "SERVICE"))
        delivered = any(e.entity_id == LEAD_ID and e.kind == "DELIVERY" for e in svc)
        # The manager never burns below 0: clip, unless a delivery refilled the tank first.
        burn = expected_burn if delivered else min(expected_burn, fuel_before)
        refill_pct = max(0.0, fuel_after - (fuel_before - burn)) if refill else 0.0
        self.burn_total_pct += burn
        self.refill_total_pct += refill_pct
        # bookkeeping for the summary
        self.distance_m += math.dist(lead_before.position_m[:2], lead.position_m[:2])
        self._slip_sum += 0.5 * (lead.slip_left + lead.slip_right)
        self._slip_n += 1
        hit = lead.hull_collision_count > 0
        if hit and not self._in_collision:
            self.hull_collisions += 1
        self._in_collision = hit
        # 7. manifest
        self.tick = k
        self.manifest = self._build_manifest()
        self._check_end(lead)
        return TickRecord(
            tick=k,
            manifest=self.manifest,
            states=states,
            command=Command(fwd, cmd.yaw_rate_rps, cmd.request_resupply),
            burn_pct=burn,
            refill_pct=refill_pct,
            services=svc,
            events=list(trig),
        )

    def _follower_requests(self, k: int) -> list:
        """Followers ask for resupply on their own, below the lead SUT's threshold.

        Each follower is its own ``LogisticsManager`` entity: its request is one service trial
        (SUCCESS, DENIAL with its cooldown, or LATENCY) like the lead's. It asks once its fuel
        is below :attr:`request_pct` (the lead SUT's: ``greedy_request_pct`` or
        ``risk_aware_request_pct``), unless it is waiting for a delivery, disabled, or in a
        denial cooldown.
        """
        logistics = self.logistics
        return [
            logistics.request_service(eid, k)
            for eid in logistics.may_request(self.request_pct, k)
            if eid != LEAD_ID
        ]

    def _lead_command(self, k: int) -> Command:
        if self.command_source is not None:
            ext = self.command_source(k).get(LEAD_ID)
            if ext is not None:
                return command_from_wire(ext)
        if self.outcome is not None or (
            self.logistics.state(LEAD_ID).status is OperationalStatus.DISABLED
        ):
            return Command()
        return self.sut.observe(self.observation(), self.states[LEAD_ID])

    def observation(self, manifest: ScenarioManifest | None = None) -> ScenarioManifest:
        """What the built-in SUT observes of ``manifest`` (default: the latest one).

        With ``[sensing] partial_observability`` on: the manifest without the entities the
        lead's sensor does not see (line of sight over the terrain, range, the manifest's
        visibility; the goal marker is always kept); otherwise the manifest itself. An
        external SUT (UDP commands) receives the complete published manifest.
        """
        m = self.manifest if manifest is None else manifest
        if self.sensor is None or m is None:
            return m  # type: ignore[return-value]
        if not isinstance(m, ScenarioManifest):  # the fast-codec struct (``fast_manifest``)
            m = m.to_model()
        return observed_manifest(m, self.scenario.heightmap, LEAD_ID, self.sensor)

    def _steer_to(self, cmd: Command) -> Command:
        """Turn a waypoint command into forward speed and yaw rate for the lead."""
        if cmd.waypoint_xy is None:
            return cmd
        st = self.states[LEAD_ID]
        tx, ty = cmd.waypoint_xy
        x, y = st.position_m[0], st.position_m[1]
        err = (math.atan2(ty - y, tx - x) - st.yaw_rad + math.pi) % (2 * math.pi) - math.pi
        v = self.config.vehicle
        dist = math.hypot(tx - x, ty - y)
        fwd = 0.0 if abs(err) > 1.0 or dist < 1.0 else min(v.max_speed_mps, dist) * math.cos(err)
        yaw = max(-v.max_yaw_rate_rps, min(v.max_yaw_rate_rps, 2 * err)) if dist >= 1.0 else 0.0
        return Command(fwd, yaw, cmd.request_resupply)

    def _sut_fault(self, fault: SutFault, when: str) -> None:
        self.outcome = EpisodeOutcome.SUT_FAULT
        self.sut_fault = fault.kind
        self.outcome_reason = f"SUT fault {when}: {fault}"
        log.info("episode %s seed %d: %s", self.config.scenario_id, self.seed, self.outcome_reason)

    def _check_end(self, lead: VehicleState) -> None:
        if self.outcome is not None:
            return
        cfg = self.config
        gx, gy = self.scenario.goal_xy
        st = self.logistics.state(LEAD_ID)
        x, y = lead.position_m[0], lead.position_m[1]
        if math.hypot(gx - x, gy - y) <= cfg.mission.goal_radius_m:
            self.outcome = EpisodeOutcome.COMPLETED
            self.arrival_fuel_pct = st.fuel_pct
            self.outcome_reason = f"reached the goal at tick {self.tick}"
        elif st.status is OperationalStatus.DISABLED:
            self.outcome = EpisodeOutcome.STARVED
            self.outcome_reason = f"fuel exhausted at tick {self.tick}"
        elif lead.immobilised:
            self.outcome = EpisodeOutcome.IMMOBILIZED
            self.outcome_reason = f"immobilised at tick {self.tick}"
        elif not self._inside(lead.position_m):
            self.outcome = EpisodeOutcome.IMMOBILIZED
            self.outcome_reason = f"left the map at tick {self.tick}"
        elif self.tick >= cfg.mission.max_ticks:
            self.outcome = EpisodeOutcome.TIMEOUT
            self.outcome_reason = f"max_ticks={cfg.mission.max_ticks} reached"

    def _inside(self, p: tuple[float, float, float]) -> bool:
        b = self.bounds
        return b.x_min_m <= p[0] <= b.x_max_m and b.y_min_m <= p[1] <= b.y_max_m

    @property
    def done(self) -> bool:
        """True once an outcome is decided."""
        return self.outcome is not None

    @property
    def mean_slip(self) -> float:
        """Mean track slip of the lead over the ticks so far (0..1)."""
        return self._slip_sum / self._slip_n if self._slip_n else 0.0

    # ------------------------------------------------------------------------------ manifest
    def _environment(self, tick: int) -> EnvironmentState:
        env = self.config.environment
        t_h = (env.time_of_day_h + tick * self.dt_s / 3600.0) % 24.0
        # A simple equinox sun at mid latitude: azimuth sweeps east -> south -> west.
        az = (t_h / 24.0 * 360.0 + 180.0) % 360.0
        el = 50.0 * math.sin(math.pi * (t_h - 6.0) / 12.0)
        return EnvironmentState(
            time_of_day_h=float(t_h),
            visibility_m=float(self.environment.visibility_m),
            fog_density=float(self.environment.fog_density),
            sun_azimuth_deg=float(az),
            sun_elevation_deg=float(el),
            threat_level=self.constraints.threat_level,
        )

    def _fleet(
        self, physical: list[VehicleState], before: Mapping[str, VehicleState] | None = None
    ) -> FleetStates:
        """Every entity's state: the backend's vehicles, then the followers on the trail.

        A follower out of fuel stays where it stopped, at rest (the trail moves on without it).
        """
        phys = dict(zip(self.physical_ids, physical, strict=True))
        trail = self._convoy
        if trail is None:
            return FleetStates(phys)
        cols = trail.follower_columns()
        ids = self.entity_ids[self.n_physical :]
        if isinstance(before, FleetStates) and before.columns is not None:
            # The logistics registered every entity in this order (see __init__).
            stopped = self.logistics.disabled()[self.n_physical :]
            cols = cols.stopped(stopped, before.columns)
        return FleetStates(phys, ids, cols, trail)

    def _motion(self, states: Mapping[str, VehicleState]) -> tuple[np.ndarray, ...]:
        """Speed, slope and the immobilised flag of every entity, in registration order."""
        n = len(self.entity_ids)
        speed, slope, immob = np.zeros(n), np.zeros(n), np.zeros(n, dtype=bool)
        physical = states.physical if isinstance(states, FleetStates) else states
        for i, eid in enumerate(self.entity_ids[: len(physical)]):
            st = physical[eid]
            speed[i], slope[i], immob[i] = st.speed_mps, st.slope_deg, st.immobilised
        if isinstance(states, FleetStates) and states.columns is not None:
            speed[len(physical) :] = states.columns.speed
            slope[len(physical) :] = states.columns.slope
        return speed, slope, immob

    def _build_manifest(
        self,
        states: Mapping[str, VehicleState] | None = None,
        tick: int | None = None,
        *,
        fast: bool | None = None,
    ) -> ScenarioManifest:
        states = self.states if states is None else states
        tick = self.tick if tick is None else tick
        cols = entity_columns(states, self.logistics, self.bounds)
        snap = self.constraints.snapshot()
        fields = {
            "scenario_id": self.config.scenario_id,
            "tick": tick,
            "sim_time_s": float(tick * self.dt_s),
            "world_bounds": self.bounds,
            "environment": self._environment(tick),
            "constraints": ActiveConstraints(
                interdiction_rate=float(snap.interdiction_p),
                latency_ticks=int(snap.latency_ticks),
                fuel_leak_pct_per_tick=float(snap.fuel_leak_pct_per_tick),
                speed_limit_factor=float(snap.speed_limit_factor),
            ),
        }
        if self.fast_manifest if fast is None else fast:
            manifest, self.manifest_bytes = fast_manifest(cols, (self._goal_entity,), **fields)
            return manifest
        return pydantic_manifest(cols, (self._goal_entity,), **fields)

    def close(self) -> None:
        """Release the backend."""
        self.backend.close()

    def service_counts(self) -> dict[str, int]:
        """SERVICE trial outcomes of the lead: ``{"success", "denial", "latency"}``."""
        counts = {"success": 0, "denial": 0, "latency": 0}
        for e in self.logistics.log:
            if e.entity_id == LEAD_ID and e.kind == "SERVICE" and e.outcome is not None:
                counts[ServiceOutcome(e.outcome).value.lower()] += 1
        return counts

    def summary_fields(self) -> dict[str, Any]:
        """Episode figures so far (the kernel part of the episode summary)."""
        return {
            "outcome": self.outcome.value if self.outcome else None,
            "reason": self.outcome_reason,
            "ticks": self.tick,
            "fuel_on_arrival_pct": self.arrival_fuel_pct,
            "final_fuel_pct": self.logistics.state(LEAD_ID).fuel_pct,
            "distance_m": self.distance_m,
            "service": self.service_counts(),
            "sut_fault": self.sut_fault,
            "hull_collisions": self.hull_collisions,
            "mean_slip": self.mean_slip,
        }
