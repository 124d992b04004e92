"""The Environment Logic Kernel: the deterministic tick loop of a supply run.

Each tick ``k`` (1, 2, ...) runs, in this order:

1. **events**: scripted events due at ``k`` and those an external source (ZeroMQ subscriber)
   delivered are submitted to the :class:`TriggerManager`, which applies them in
   ``(tick, event_id)`` order to the :class:`ConstraintManager` and the environment; with
   ``[weather]``, the tick's rain moves the soil's moisture every ``weather.update_s``
   (:mod:`mjtestbed.kernel.weather`), and a change of the classes reaches the scenario, the
   backend and the SUTs (:meth:`EnvironmentLogicKernel.weather_tick`);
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

import functools
import logging
import math
import struct
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from mjtestbed.enums import EpisodeOutcome, EventTopic, OperationalStatus, ServiceOutcome
from mjtestbed.errors import ConfigError
from mjtestbed.fleet.units import Unit, mission_outcome, plan_units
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
from mjtestbed.icd import fast as icd_fast
from mjtestbed.kernel.backends import (
    DriveCommand,
    Immobilisation,
    KinematicBackend,
    PhysicsBackend,
    Pose2D,
    SurfaceGrid,
    VehicleState,
    soil_traction,
)
from mjtestbed.kernel.config import EpisodeConfig
from mjtestbed.kernel.convoy import ConvoyTrail, FleetStates
from mjtestbed.kernel.manifest import entity_columns, fast_manifest, pydantic_manifest
from mjtestbed.kernel.scenario import Scenario, build_scenario
from mjtestbed.kernel.weather import SoilWeather

if TYPE_CHECKING:
    from mjtestbed.fleet.rendezvous import Rendezvous
from mjtestbed.logistics import ConstraintManager, LogisticsManager
from mjtestbed.logistics.constraints import ConstraintConfig
from mjtestbed.logistics.triggers import EnvironmentConditions, TriggerManager
from mjtestbed.sensing import SensorParams, observed_manifest
from mjtestbed.sut.planners import default_request_pct, make_sut
from mjtestbed.sut.protocol import Command, MissionContext, Sut, SutFault, command_from_wire

log = logging.getLogger(__name__)

_F64X3 = struct.Struct("<3d")  # three floats' bits (the constraints part's key)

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


@dataclass(frozen=True)
class SupplyTick:
    """What a rendezvous episode's supply did in one tick, for the recording.

    Attributes:
        routes: each tanker's route (an (n, 2) array of x y, m; the same array while the
            route is the same), or None while it has none.
        exposure_s: each unit's time seen by a threat (line of sight within its radius) so
            far, s.
        threats: the threats placed so far (configured, then by events).
        exposure_map: gives the cells the threats see (a bool grid, row 0 north), or None
            without threats; made only when called.
    """

    routes: Mapping[str, np.ndarray | None]
    exposure_s: Mapping[str, float]
    threats: int
    exposure_map: Callable[[], np.ndarray | None]


@dataclass
class TickRecord:
    """What one tick did (kept per tick when ``keep_trace``; the last one always).

    Attributes:
        tick: tick number.
        manifest: the validated manifest of this tick.
        states: telemetry per entity id.
        command: the first vehicle's command (the SUT's).
        burn_pct: fuel charged to the first vehicle this tick (eq. 5 + idle + leak), %.
        refill_pct: fuel delivered to the first vehicle this tick, %.
        services: logistics log entries of this tick (all entities).
        events: trigger records of this tick.
        commands: every unit's command (capped), by entity id.
        supply: a rendezvous episode's supply this tick (each tanker's route, each unit's
            exposure), None under the paper's trial.
    """

    tick: int
    manifest: ScenarioManifest
    states: dict[str, VehicleState]
    command: Command
    burn_pct: float = 0.0
    refill_pct: float = 0.0
    services: list = field(default_factory=list)
    events: list = field(default_factory=list)
    commands: dict[str, Command] = field(default_factory=dict)
    supply: SupplyTick | None = None

    @property
    def lead_id(self) -> str:
        """Id of the tick's first vehicle: the SUT's (``vehicle-0``), or a fleet's first unit."""
        return next(iter(self.states))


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


def reset_worlds(worlds: Sequence[EnvironmentLogicKernel]) -> list[ScenarioManifest]:
    """Reset every world (place its vehicles, plan its SUT's route); their tick-0 manifests."""
    placed = _physics(worlds, [w.spawn_poses() for w in worlds], reset=True)
    return [w.finish_reset(p) for w, p in zip(worlds, placed, strict=True)]


def tick_worlds(worlds: Sequence[EnvironmentLogicKernel]) -> list[TickRecord]:
    """The tick, for one world or many: every world that has not ended advances one tick.

    Each world runs its events and commands (:meth:`~EnvironmentLogicKernel.begin_tick`), the
    physics steps all of them (a :class:`~mjtestbed.kernel.backends.WorldsBackend` in one call
    for all its worlds, any other backend world by world), and each world takes its telemetry
    through fuel, services, outcome and manifest (:meth:`~EnvironmentLogicKernel.end_tick`).
    World ``w`` of many is therefore the same computation as world ``w`` run alone.

    Returns:
        The :class:`TickRecord` of each world that ticked, in the order given.
    """
    live = [w for w in worlds if not w.ended]
    drives = [w.begin_tick() for w in live]
    physical = _physics(live, drives, reset=False)
    return [w.end_tick(p) for w, p in zip(live, physical, strict=True)]


def _physics(
    worlds: Sequence[EnvironmentLogicKernel],
    args: Sequence[Sequence[Pose2D]] | Sequence[Sequence[DriveCommand]],
    *,
    reset: bool,
) -> list[list[VehicleState]]:
    """Reset (spawn poses) or step (drives) the backends of ``worlds``; states per world."""
    out: list[list[VehicleState]] = [[] for _ in worlds]
    groups: dict[int, list[int]] = {}
    for i, w in enumerate(worlds):
        groups.setdefault(id(w.backend), []).append(i)
    for rows in groups.values():
        backend = worlds[rows[0]].backend
        if _steps_worlds(type(backend)):
            slots = [worlds[i].backend_slot for i in rows]
            call = backend.reset_worlds if reset else backend.step_worlds
            for i, states in zip(rows, call(slots, [args[i] for i in rows]), strict=True):
                out[i] = states
        else:
            for i in rows:
                out[i] = backend.reset(args[i]) if reset else backend.step(args[i])
    return out


@functools.cache
def _steps_worlds(backend_type: type) -> bool:
    """Whether a backend of this type is a :class:`WorldsBackend` (asked once per type: a
    runtime-checkable protocol's ``isinstance`` walks its members every call)."""
    return all(callable(getattr(backend_type, m, None)) for m in ("reset_worlds", "step_worlds"))


class EnvironmentLogicKernel:
    """Runs one supply-run episode tick by tick.

    Args:
        config: the episode config.
        seed: the episode seed (>= 0).
        sut: a SUT instance or a built-in name; None uses ``config.sut``. Ignored for entities
            an external ``command_source`` commands.
        backend: a :class:`PhysicsBackend`, a :class:`WorldsBackend` shared with other worlds
            (this world's vehicles are its slot ``backend_slot``), or ``"mujoco"`` /
            ``"kinematic"`` / ``"warp"``; None uses ``config.backend``.
        scenario: a prebuilt scenario (default: :func:`build_scenario` of config and seed).
        event_source: external events (e.g. ``EventSubscriber.poll``), polled every tick.
        command_source: external SUT commands, polled every tick; when it returns a command for
            the lead, that command replaces the built-in SUT's.
        stop_at_outcome: end the episode at its outcome (headless); False keeps ticking with
            the lead stopped (a live SIL session runs for its duration).
        fast_manifest: build each tick's manifest as the :mod:`mjtestbed.icd.fast` struct
            (validated from its wire bytes, kept in :attr:`manifest_bytes`) instead of the
            pydantic model: the same message, several times cheaper (live SIL sessions).
        backend_slot: this world's slot in a shared :class:`WorldsBackend`.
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
        backend_slot: int = 0,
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
        self.backend_slot = int(backend_slot)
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
        self.weather = (
            SoilWeather(config.weather, sc.base_analysis, sc.analysis, self.dt_s)
            if config.weather is not None and sc.base_analysis is not None
            else None
        )
        self.logistics = LogisticsManager(
            config.logistics.manager_config(), self.constraints, rng=sc.streams.service
        )
        self.units = self._plan_units(sut)
        self._groups = self._sut_groups()
        self._shared_suts = {id(sut) for sut, units in self._groups if len(units) > 1}
        if config.fleet.active:
            self.entity_ids = [u.id for u in self.units]
            self.n_physical = len(self.units)
        else:
            self.entity_ids = [follower_id(i) for i in range(config.entities)]
            self.n_physical = 1 + min(config.physical_followers, config.entities - 1)
        for i, eid in enumerate(self.entity_ids):  # in this order: the tick reads columns by it
            u = self.units[i] if config.fleet.active else None
            if u is None:
                self.logistics.add_entity(eid)
            else:
                self.logistics.add_entity(eid, fuel_pct=u.fuel_pct, profile=u.platform)
        self.physical_ids = self.entity_ids[: self.n_physical]
        self._follower_ids = tuple(self.entity_ids[self.n_physical :])  # the convoy's, in order
        self.rendezvous = self._new_rendezvous()
        self._plans_logistics = self.rendezvous is not None and self.rendezvous.planner is None
        if self._plans_logistics:  # the SUT is the logistics planner too (protocol 2)
            if not hasattr(self.sut, "observe_logistics"):
                raise ConfigError(
                    "resupply.planner='external': the logistics planner is a lockstep SUT; run "
                    "with --sut-cmd or --sut-endpoint (protocol 2), or choose nearest or covered"
                )
            self._shared_suts.add(id(self.sut))
        self._orders: list[Any] = []  # the external planner's orders of this tick
        self._planned: list = []  # what the planner's orders logged this tick
        self._threat_events: dict[int, Event] = {}  # THREAT_VECTOR events with a place, pending
        self._convoy = self._new_convoy()
        self._trails = self._new_trails()
        self._led = {u.id: i in self._trails for i, u in enumerate(self.units)}  # others follow it
        self._spawn_manifest: ScenarioManifest | None = None
        self._constraints_part: tuple[tuple[bytes, int], ActiveConstraints] | None = None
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
        self.read_soil(sc.analysis)
        self._scripted = scripted_timeline(config)
        self._scripted_pos = 0
        self.tick = 0
        self.manifest: ScenarioManifest | None = None
        self.states: Mapping[str, VehicleState] = {}
        self.outcome: EpisodeOutcome | None = None
        self.outcome_reason = ""
        self.sut_fault: str | None = None

    def read_soil(self, analysis: Any) -> None:
        """The soil the fuel burn and the immobilised reasons read (None: no soil layer); call
        it again with a reclassified soil-aware analysis (with ``backend.update_soil``)."""
        self.soil = soil_traction(analysis)
        self._soil_grid = SurfaceGrid(analysis) if self.soil is not None else None

    def _soil_terms(self, states: Mapping[str, VehicleState]) -> np.ndarray | None:
        """Every entity's soil burn term ``ΔR/R_firm`` under it, in registration order (None
        without soil or where all of them stand on firm ground: the paper's burn)."""
        if self.soil is None or self._soil_grid is None:
            return None
        n = len(self.entity_ids)
        x, y = np.zeros(n), np.zeros(n)
        physical = states.physical if isinstance(states, FleetStates) else states
        for i, eid in enumerate(self.entity_ids[: len(physical)]):
            x[i], y[i] = physical[eid].position_m[0], physical[eid].position_m[1]
        if isinstance(states, FleetStates) and states.columns is not None:
            x[len(physical) :] = states.columns.x
            y[len(physical) :] = states.columns.y
        terms = self.soil.burn_term[self._soil_grid.rc_arrays(x, y)]
        return terms if terms.any() else None

    def _soil_why(self, st: VehicleState) -> str:
        """``", <why>"`` when the soil under ``st`` explains its stop, else ``""``."""
        if self.soil is None or self._soil_grid is None:
            return ""
        r, c = self._soil_grid.rc_clamped(st.position_m[0], st.position_m[1])
        why = self.soil.why_stopped(r, c, st.pitch_deg)
        return f", {why}" if why else ""

    # ------------------------------------------------------------------------------ set-up
    def _plan_units(self, sut: Sut | str | None) -> list[Unit]:
        """The world's vehicles: the fleet's units, or the SUT's vehicle alone."""
        sc, cfg = self.scenario, self.config
        if not cfg.fleet.active:
            lead = Unit(LEAD_ID, start=(*sc.start_xy, sc.start_yaw_rad), goal_xy=sc.goal_xy)
            lead.sut, lead.request_pct = self.sut, self.request_pct
            return [lead]
        units = plan_units(
            cfg.fleet,
            sc,
            clearance_m=cfg.mission.clearance_m,
            min_distance_m=cfg.mission.min_distance_m,
        )
        for i, u in enumerate(units):
            if u.role != "manoeuvre":
                continue
            if i == 0:  # the kernel's SUT (given, or the unit's planner) drives the first unit
                if sut is None and u.sut_name not in (None, "external"):
                    self.sut = make_sut(u.sut_name)
                    self._bind_sut_name()
                u.sut = self.sut
            elif u.sut_name == "external":  # the kernel's SUT commands it too
                u.sut = self.sut if hasattr(self.sut, "observe_fleet") else make_sut(self.sut_name)
            else:
                u.sut = make_sut(u.sut_name or cfg.sut)
            u.request_pct = default_request_pct(
                getattr(u.sut, "name", ""), cfg.greedy_request_pct, cfg.risk_aware_request_pct
            )
        for u in units:  # a follower asks for fuel at its leader's threshold
            if u.follow is not None:
                u.request_pct = units[u.follow].request_pct
        return units

    def _new_rendezvous(self) -> Rendezvous | None:
        """Resupply as physics (``resupply.model = "rendezvous"``), or None for the trial."""
        cfg = self.config
        if not cfg.resupply.physical:
            return None
        from mjtestbed.fleet.rendezvous import Rendezvous

        lm = self.logistics.config
        return Rendezvous(
            cfg.resupply,
            self.units,
            self.scenario,
            self.logistics,
            dt_s=self.dt_s,
            refill_pct=lm.refill_fuel_pct,
            cooldown_ticks=lm.denial_cooldown_ticks,
            max_speed_mps=cfg.vehicle.max_speed_mps,
            max_yaw_rate_rps=cfg.vehicle.max_yaw_rate_rps,
            time_of_day_h=cfg.environment.time_of_day_h,
            spacing_m=cfg.fleet.spacing_m,
            discovery=self.sensor,  # partial observability: threats are known once seen
        )

    def _sut_groups(self) -> list[tuple[Sut, list[Unit]]]:
        """Each SUT object with the units it commands, in fleet order."""
        groups: dict[int, tuple[Sut, list[Unit]]] = {}
        for u in self.units:
            if u.sut is not None:
                groups.setdefault(id(u.sut), (u.sut, []))[1].append(u)
        return list(groups.values())

    def _fleet_commands(self, k: int) -> dict[str, Command]:
        """The commands of the units a multi-unit SUT commands: one observation for all."""
        out: dict[str, Command] = {}
        self._orders = []
        for sut, units in self._groups:
            plans = sut is self.sut and self._plans_logistics  # asked every tick, units or not
            if (len(units) < 2 and not plans) or self.outcome is not None:
                continue
            live = [
                u
                for u in units
                if u.outcome is None
                and self.logistics.status(u.id) is not OperationalStatus.DISABLED
            ]
            if not live and not plans:
                continue
            telemetry = {u.id: self.states[u.id] for u in live}
            try:
                seen = self.observation(entity_id=[u.id for u in live or units])  # what they see
                if plans:
                    view = self.rendezvous.view(k, self.states)  # type: ignore[union-attr]
                    cmds, self._orders = sut.observe_logistics(seen, telemetry, view)  # type: ignore[attr-defined]
                    out.update(cmds)
                else:
                    out.update(sut.observe_fleet(seen, telemetry))
            except SutFault as fault:
                self._sut_fault(fault, f"at tick {k}")  # its units stop; the tick runs, then ends
        return out

    def _new_trails(self) -> dict[int, ConvoyTrail]:
        """A fleet's trails, one per unit that others follow (its followers drive on it)."""
        if not self.config.fleet.active:
            return {}
        counts: dict[int, int] = {}
        for u in self.units:
            if u.follow is not None:
                counts[u.follow] = counts.get(u.follow, 0) + 1
        sc = self.scenario
        return {
            i: ConvoyTrail(
                sc.analysis,
                self.units[i].start[:2],
                self.units[i].start[2],
                n,
                spacing_m=self.config.fleet.spacing_m,
                dt_s=self.dt_s,
                first_kinematic=n + 1,
            )
            for i, n in counts.items()
        }

    def _bind_sut_name(self) -> None:
        """Take the SUT's name, and the resupply threshold that goes with it."""
        self.sut_name = getattr(self.sut, "name", type(self.sut).__name__)
        # Fuel share below which the lead's SUT asks for resupply, % (the followers use it too).
        self.request_pct = default_request_pct(
            self.sut_name, self.config.greedy_request_pct, self.config.risk_aware_request_pct
        )
        units = getattr(self, "units", None)
        if units and units[0].sut is self.sut:
            units[0].request_pct = self.request_pct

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
            from mjtestbed.kernel.warp_backend import WarpWorlds

            return WarpWorlds.from_configs([self.config], [self.scenario])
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

    def mission_context(self, unit: Unit | None = None) -> MissionContext:
        """What the SUT of ``unit`` (default: the first) is told before the run."""
        u = self.units[0] if unit is None else unit
        ctx = mission_context_for(
            self.scenario,
            self.config,
            entity_id=u.id,
            request_pct=u.request_pct,
            critical_fuel_pct=self.logistics.config.critical_fuel_pct,
            seed=self.seed,
        )
        ctx = replace(ctx, platform=u.platform or self.config.logistics.profile)
        if self.config.fleet.active:
            ctx = replace(ctx, start_xy=u.start[:2], goal_xy=u.goal_xy)
        return ctx

    def spawn_poses(self) -> list[tuple[float, float, float]]:
        """``(x, y, heading)`` of the backend's vehicles: the fleet's units in order, or the
        lead and its physical followers."""
        if self.config.fleet.active:
            return [u.start for u in self.units]
        sc = self.scenario
        poses = [(sc.start_xy[0], sc.start_xy[1], sc.start_yaw_rad)]
        if self._convoy is not None:
            poses.extend(self._convoy.slot(i) for i in range(1, self.n_physical))
        return poses

    def _new_convoy(self) -> ConvoyTrail | None:
        """The followers' trail at the start (None without followers)."""
        sc, n = self.scenario, self.config.entities
        if n <= 1 or self.config.fleet.active:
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
        return self._drive_to_slot(follower_id(i), self._convoy.slot(i), LEAD_ID)  # type: ignore[union-attr]

    def _drive_to_slot(
        self, fid: str, slot: tuple[float, float, float], leader_id: str
    ) -> tuple[float, float]:
        """Drive vehicle ``fid`` toward its trail ``slot``: the leader's speed fed forward plus a
        pull proportional to the distance, so it keeps its gap with a small steady lag."""
        if self.logistics.status(fid) is OperationalStatus.DISABLED:
            return (0.0, 0.0)
        st = self.states[fid]
        tx, ty, _ = slot
        x, y = st.position_m[0], st.position_m[1]
        dist = math.hypot(tx - x, ty - y)
        if dist < 1.5:
            return (0.0, 0.0)
        v = self.config.vehicle
        err = (math.atan2(ty - y, tx - x) - st.yaw_rad + math.pi) % (2 * math.pi) - math.pi
        # Feed-forward of the lead's speed plus a pull toward the slot: a small steady lag.
        pull = self.states[leader_id].speed_mps + 0.5 * (dist - 1.0)
        fwd = 0.0 if abs(err) > 1.0 else min(v.max_speed_mps, max(0.0, pull)) * math.cos(err)
        return (fwd, max(-v.max_yaw_rate_rps, min(v.max_yaw_rate_rps, 2.0 * err)))

    def reset(self) -> ScenarioManifest:
        """Place the vehicles, plan the SUT's route and emit the manifest of tick 0.

        A :class:`SutFault` while the SUT connects or plans ends the episode at tick 0 with
        ``SUT_FAULT``.
        """
        return reset_worlds([self])[0]

    def finish_reset(self, physical: list[VehicleState]) -> ScenarioManifest:
        """The rest of :meth:`reset` once the backend placed the vehicles (``physical``)."""
        self.tick = 0
        self.states = self._fleet(physical)
        try:
            prepare = getattr(self.sut, "prepare", None)
            if prepare is not None:
                prepare()  # a remote SUT connects here and announces its name
                self._bind_sut_name()
            for sut, units in self._groups:
                contexts = [self.mission_context(u) for u in units]
                if sut is self.sut and self._plans_logistics:
                    sut.reset_fleet(contexts, logistics=self.rendezvous.start(self.states))  # type: ignore[union-attr, attr-defined]
                elif len(units) > 1:  # one SUT commands several units (lockstep protocol 2)
                    sut.reset_fleet(contexts)
                else:
                    sut.reset(contexts[0])
        except SutFault as fault:
            self._sut_fault(fault, "before tick 1")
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
        if self.ended:
            raise ConfigError(f"episode already ended at tick {self.tick} ({self.outcome.value})")
        return tick_worlds([self])[0]

    @property
    def ended(self) -> bool:
        """True once the episode has an outcome and stops there (``stop_at_outcome``)."""
        return self.outcome is not None and self.stop_at_outcome

    def begin_tick(self) -> list[DriveCommand]:
        """Stages 1-2 of the next tick (events, commands); the drive of each backend vehicle."""
        k = self.tick + 1
        # 1. events
        events = self._scripted_due(k)
        if self.event_source is not None:
            events.extend(self.event_source(k))
        if events:
            self.triggers.submit(events)
        trig = self.triggers.step(k)
        if self.rendezvous is not None:
            self._place_threats(events, trig)
        if self.weather is not None:
            self.weather_tick(k)
        # 2. commands: each manoeuvre unit's SUT (or an external command), each follower's
        # gap keeping; the constraints cap the speed
        limit = self.constraints.table.speed_limit_factor * self.config.vehicle.max_speed_mps
        cmds: list[Command] = []
        drive: list[DriveCommand] = []
        fleet_cmds = self._fleet_commands(k) if self.config.fleet.active else {}
        tankers = {}
        self._planned = []
        if self.rendezvous is not None:  # the logistics planner's orders, then the tankers' drives
            mark = self.logistics.log_size
            self.rendezvous.discover(self.states, self.manifest.environment)
            self.rendezvous.plan(k, self.states, self._orders)
            self._planned = self.logistics.entries_since(mark)
            tankers = self.rendezvous.commands(self.states)
        for u in self.units:
            if u.id in tankers:
                cmd = Command(*tankers[u.id])
            elif u.follow is not None:
                cmd = Command()
                if u.outcome is None:
                    leader = self.units[u.follow]
                    slot = self._trails[u.follow].slot(u.rank)
                    cmd = Command(*self._drive_to_slot(u.id, slot, leader.id))
            else:
                try:
                    cmd = self._steer_to(self._unit_command(u, k, fleet_cmds), u.id)
                except SutFault as fault:
                    self._sut_fault(fault, f"at tick {k}")  # it stops; the tick runs, then ends
                    cmd = Command()
                if self.rendezvous is not None and self.rendezvous.holds(u):
                    # it waits for its tanker: where it asked, or at its rendezvous point
                    cmd = Command(*self.rendezvous.customer_command(u, self.states))
            cap = limit * self.config.fleet.lead_speed_factor if self._led[u.id] else limit
            fwd = max(-cap, min(cap, cmd.forward_mps))
            cmds.append(Command(fwd, cmd.yaw_rate_rps, cmd.request_resupply))
            drive.append((fwd, cmd.yaw_rate_rps))
        self._pending = (k, cmds, trig)
        drive.extend(self._follow_command(i) for i in range(len(self.units), self.n_physical))
        return drive

    def weather_tick(self, k: int) -> None:
        """Tick ``k``'s weather: the rain moves the moisture every ``weather.update_s``.

        After each moisture update the scenario holds the new soil-aware analysis (the
        samplers and a later mission context read it), and a backend with an
        ``update_soil(analysis)`` method is handed it: its ``soil.layer`` has the new wetness
        and strength, its ``classes`` the new classes; the method may change how the backend
        moves its vehicles from the next physics step on, and returns nothing. A backend shared
        by several worlds is told through ``update_world_soil(slot, analysis)`` (this world's
        slot), when it has one. When a class changed, the
        tankers' route planner routes on the new classes, and every SUT with a
        ``reclassify(event)`` method gets the :class:`~mjtestbed.sut.protocol.Reclassification`
        before its next observation.
        """
        moved, event = self.weather.advance(k, self.environment.precipitation_mm_h)  # type: ignore[union-attr]
        if not moved:
            return
        analysis = self.weather.analysis  # type: ignore[union-attr]
        self.scenario = replace(self.scenario, analysis=analysis)
        self.read_soil(analysis)  # the burn's soil term and the immobilised reasons follow it
        if _steps_worlds(type(self.backend)):
            update_world = getattr(self.backend, "update_world_soil", None)
            if update_world is not None:
                update_world(self.backend_slot, analysis)
        elif (update := getattr(self.backend, "update_soil", None)) is not None:
            update(analysis)
        if event is None:
            return
        log.info(
            "episode %s seed %d: weather reclassified %d cells at tick %d (revision %d)",
            self.config.scenario_id, self.seed, event.changed.size, k, event.revision,
        )  # fmt: skip
        if self.rendezvous is not None:
            self.rendezvous.reclassify(self.scenario)
        for sut, _ in self._groups:
            hook = getattr(sut, "reclassify", None)
            if hook is not None:
                hook(event)

    def _place_threats(self, events: list[Event], applied: Sequence[Any]) -> None:
        """A ``THREAT_VECTOR`` event with ``position_m`` and ``radius_m`` places a threat of
        the rendezvous model when it takes effect (applied, or of a type no rule knows)."""
        for ev in events:
            pl = ev.payload
            if ev.topic == EventTopic.THREAT_VECTOR and pl.position_m and pl.radius_m:
                self._threat_events.setdefault(ev.event_id, ev)
        for r in applied:
            if r.result in ("APPLIED", "UNKNOWN") and r.event_id in self._threat_events:
                ev = self._threat_events.pop(r.event_id)  # once, however many rules applied
                self.rendezvous.add_threat(ev.event_id, ev.payload.position_m, ev.payload.radius_m)  # type: ignore[union-attr]

    def end_tick(self, physical: list[VehicleState]) -> TickRecord:
        """Stages 4-7 of the tick :meth:`begin_tick` began, from the backend's ``physical``
        telemetry (stage 3): telemetry, fuel, services, outcome and manifest."""
        k, cmds, trig = self._pending
        units = self.units
        before = [self.states[u.id] for u in units]
        if self._convoy is not None:
            lead = physical[0]
            self._convoy.update((lead.position_m[0], lead.position_m[1]))
        for i, trail in self._trails.items():
            trail.update((physical[i].position_m[0], physical[i].position_m[1]))
        states = self._fleet(physical, self.states)
        self.states = states
        # 5. fuel: each unit is charged its burn at the fuel it had (the manager's record)
        lm = self.logistics
        n = len(units)
        fuel_before = lm.fuel_column()[:n].tolist()
        soil = self._soil_terms(states)
        motion = self._motion(states)
        svc = [*self._planned, *lm.tick_arrays(k, *motion, soil_term=soil)]
        expected = lm.tick_burns()[:n].tolist()
        # 6. services
        for u, cmd in zip(units, cmds, strict=True):
            if cmd.request_resupply:
                svc.extend(self._ask(u, k, states))
        svc.extend(self._follower_requests(k, states))
        if self.rendezvous is not None:  # everything it logged: transfers, outcomes, status
            mark = self.logistics.log_size
            self.rendezvous.step(k, states)
            svc.extend(self.logistics.entries_since(mark))
        burns = []
        by_entity: dict[str, list] = {}
        for e in svc:
            by_entity.setdefault(e.entity_id, []).append(e)
        fuel_after_all = lm.fuel_column()[:n].tolist()
        for u, st, st0, f0, exp, fuel_after in zip(
            units, physical, before, fuel_before, expected, fuel_after_all, strict=False
        ):
            mine = by_entity.get(u.id)
            if mine is None:  # the common case: no service entry, the manager burnt exp
                burn, refill_pct = min(exp, f0), 0.0
            else:
                refill = any(e.kind in ("DELIVERY", "SERVICE", "TRANSFER") for e in mine)
                delivered = any(e.kind == "DELIVERY" for e in mine)
                # The manager never burns below 0: clip, unless a delivery refilled the tank.
                burn = exp if delivered else min(exp, f0)
                refill_pct = max(0.0, fuel_after - (f0 - burn)) if refill else 0.0
                for e in mine:
                    if e.kind == "SERVICE" and e.outcome is not None:
                        u.services[ServiceOutcome(e.outcome).value.lower()] += 1
            burns.append((burn, refill_pct))
            u.burn_total_pct += burn
            u.refill_total_pct += refill_pct
            # bookkeeping for the summary (a fleet's unit stops counting at its outcome)
            if u.outcome is None or not self.config.fleet.active:
                u.distance_m += math.dist(st0.position_m[:2], st.position_m[:2])
                u.slip_sum += 0.5 * (st.slip_left + st.slip_right)
                u.slip_n += 1
                hit = st.hull_collision_count > 0
                if hit and not u.in_collision:
                    u.hull_collisions += 1
                u.in_collision = hit
        # 7. manifest
        self.tick = k
        self.manifest = self._build_manifest()
        self._check_end(physical)
        return TickRecord(
            tick=k,
            manifest=self.manifest,
            states=states,
            command=cmds[0],
            burn_pct=burns[0][0],
            refill_pct=burns[0][1],
            services=svc,
            events=list(trig),
            commands={u.id: c for u, c in zip(units, cmds, strict=True)},
            supply=self._supply_tick(),
        )

    def _supply_tick(self) -> SupplyTick | None:
        rv = self.rendezvous
        if rv is None:
            return None
        return SupplyTick(
            rv.tanker_routes(),
            rv.exposure_s,
            len(rv.threats),
            lambda: rv.exposed,
        )

    def _ask(self, u: Unit, k: int, states: Mapping[str, VehicleState]) -> list:
        """A unit's request for fuel: the paper's trial, or the rendezvous planner's dispatch."""
        if self.rendezvous is None:
            return [self.logistics.request_service(u.id, k)]
        mark = self.logistics.log_size
        self.rendezvous.request(u, k, states)
        return self.logistics.entries_since(mark)

    def _follower_requests(self, k: int, states: Mapping[str, VehicleState]) -> list:
        """Followers ask for resupply on their own, below the lead SUT's threshold.

        Each follower is its own ``LogisticsManager`` entity: its request is one service trial
        (SUCCESS, DENIAL with its cooldown, or LATENCY) like the lead's. It asks once its fuel
        is below :attr:`request_pct` (the lead SUT's: ``greedy_request_pct`` or
        ``risk_aware_request_pct``), unless it is waiting for a delivery, disabled, or in a
        denial cooldown.
        """
        logistics = self.logistics
        if self.config.fleet.active:  # a fleet's followers, at their leader's threshold
            asked = []
            for u in self.units:
                if u.follow is not None and u.outcome is None:
                    if u.id in logistics.may_request(u.request_pct, k):
                        asked.extend(self._ask(u, k, states))
            return asked
        return [
            logistics.request_service(eid, k)
            for eid in logistics.may_request(self.request_pct, k)
            if eid != LEAD_ID
        ]

    def _unit_command(self, u: Unit, k: int, fleet_cmds: Mapping[str, Command]) -> Command:
        """A manoeuvre unit's command: an external one for its id, else its SUT's (for a SUT
        of several units, its answer to their one observation, ``fleet_cmds``)."""
        if self.command_source is not None:
            ext = self.command_source(k).get(u.id)
            if ext is not None:
                return command_from_wire(ext)
        if (
            self.outcome is not None
            or u.outcome is not None
            or self.logistics.status(u.id) is OperationalStatus.DISABLED
        ):
            return Command()
        if u.id in fleet_cmds:
            return fleet_cmds[u.id]
        if id(u.sut) in self._shared_suts:
            return Command()  # a SUT of several units answered for all of them (or faulted)
        return u.sut.observe(self.observation(entity_id=u.id), self.states[u.id])

    def observation(
        self,
        manifest: ScenarioManifest | None = None,
        *,
        entity_id: str | list[str] | None = None,
    ) -> ScenarioManifest:
        """What the built-in SUT of ``entity_id`` (default: the first vehicle; a list: the
        units one SUT commands) observes of ``manifest`` (default: the latest one).

        With ``[sensing] partial_observability`` on: the manifest without the entities none of
        the observers' sensors sees (line of sight over the terrain, range, the manifest's
        visibility; the goal marker is always kept); otherwise the manifest itself. An
        external SUT (UDP commands) receives the complete published manifest.
        """
        m = self.manifest if manifest is None else manifest
        if self.sensor is None or m is None:
            return m  # type: ignore[return-value]
        if not isinstance(m, ScenarioManifest):  # the fast-codec struct (``fast_manifest``)
            m = m.to_model()
        observer = self.units[0].id if entity_id is None else entity_id
        return observed_manifest(m, self.scenario.heightmap, observer, self.sensor)

    def _steer_to(self, cmd: Command, entity_id: str) -> Command:
        """Turn a waypoint command into forward speed and yaw rate for vehicle ``entity_id``."""
        if cmd.waypoint_xy is None:
            return cmd
        st = self.states[entity_id]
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

    def _check_end(self, physical: list[VehicleState]) -> None:
        """Each unit's outcome (the first that applies), then the world's."""
        if self.outcome is not None:
            return
        fleet = self.config.fleet
        for u, st in zip(self.units, physical, strict=False):
            if u.outcome is None:
                self._unit_end(u, st)
            if not fleet.active:  # one vehicle: its outcome is the episode's
                if u.outcome is not None:
                    self.outcome, self.outcome_reason = u.outcome, u.reason
                return
        if all(u.outcome is not None for u in self.units if u.role != "tanker"):
            for u in self.units:  # tankers serve until the mission is decided
                u.end(
                    EpisodeOutcome.COMPLETED, f"in service at the end (tick {self.tick})", self.tick
                )
            self.outcome, self.outcome_reason = mission_outcome(fleet, self.units)

    def _unit_end(self, u: Unit, st: VehicleState) -> None:
        cfg = self.config
        gx, gy = u.goal_xy
        x, y = st.position_m[0], st.position_m[1]
        reach = cfg.mission.goal_radius_m
        if u.follow is not None:  # a follower arrives with its leader, at its place behind it
            gx, gy, _ = self._trails[u.follow].slot(u.rank)
            if self.units[u.follow].outcome is not EpisodeOutcome.COMPLETED:
                reach = -1.0
        if u.role == "tanker":
            reach = -1.0  # a tanker has no goal of its own
        if math.hypot(gx - x, gy - y) <= reach:
            where = (
                "the goal" if u.follow is None else f"its place behind {self.units[u.follow].id}"
            )
            u.end(EpisodeOutcome.COMPLETED, f"reached {where} at tick {self.tick}", self.tick)
            u.arrival_fuel_pct = self.logistics.fuel_pct(u.id)
        elif self.logistics.status(u.id) is OperationalStatus.DISABLED:
            u.end(EpisodeOutcome.STARVED, f"fuel exhausted at tick {self.tick}", self.tick)
        elif st.immobilised:
            why = self._soil_why(st)
            u.end(EpisodeOutcome.IMMOBILIZED, f"immobilised at tick {self.tick}{why}", self.tick)
        elif not self._inside(st.position_m):
            u.end(EpisodeOutcome.IMMOBILIZED, f"left the map at tick {self.tick}", self.tick)
        elif self.tick >= cfg.mission.max_ticks:
            u.end(EpisodeOutcome.TIMEOUT, f"max_ticks={cfg.mission.max_ticks} reached", self.tick)

    def _inside(self, p: tuple[float, float, float]) -> bool:
        b = self.bounds
        return b.x_min_m <= p[0] <= b.x_max_m and b.y_min_m <= p[1] <= b.y_max_m

    @property
    def done(self) -> bool:
        """True once an outcome is decided."""
        return self.outcome is not None

    @property
    def mean_slip(self) -> float:
        """Mean track slip of the first vehicle over the ticks so far (0..1)."""
        return self.units[0].mean_slip

    @property
    def distance_m(self) -> float:
        """Distance the first vehicle drove, m."""
        return self.units[0].distance_m

    @property
    def hull_collisions(self) -> int:
        """Hull collision onsets of the first vehicle."""
        return self.units[0].hull_collisions

    @property
    def burn_total_pct(self) -> float:
        """Sum of the first vehicle's per-tick fuel burns, %."""
        return self.units[0].burn_total_pct

    @property
    def refill_total_pct(self) -> float:
        """Sum of fuel delivered to the first vehicle, %."""
        return self.units[0].refill_total_pct

    @property
    def arrival_fuel_pct(self) -> float | None:
        """The first vehicle's fuel when it reached its goal, % (None until it did)."""
        return self.units[0].arrival_fuel_pct

    # ------------------------------------------------------------------------------ manifest
    def _environment(self, tick: int) -> EnvironmentState:
        return EnvironmentState(**self._environment_values(tick))

    def _environment_values(self, tick: int) -> dict[str, Any]:
        """The fields of tick ``tick``'s :class:`EnvironmentState` (not validated)."""
        env = self.config.environment
        t_h = (env.time_of_day_h + tick * self.dt_s / 3600.0) % 24.0
        # A simple equinox sun at mid latitude: azimuth sweeps east -> south -> west.
        az = (t_h / 24.0 * 360.0 + 180.0) % 360.0
        el = 50.0 * math.sin(math.pi * (t_h - 6.0) / 12.0)
        weather = {}
        if self.weather is not None:  # the fields an episode without weather leaves out
            rain = self.weather.rate_mm_h if tick else self.weather.spell_rate_mm_h(1)
            weather = {
                "precipitation_mm_h": float(rain),
                "terrain_revision": self.weather.revision,
            }
        return {
            "time_of_day_h": float(t_h),
            "visibility_m": float(self.environment.visibility_m),
            "fog_density": float(self.environment.fog_density),
            "sun_azimuth_deg": float(az),
            "sun_elevation_deg": float(el),
            "threat_level": self.constraints.threat_level,
            **weather,
        }

    def _active_constraints(self) -> ActiveConstraints:
        """The manifest's constraints part; the same (frozen) instance while its values are
        the same to the bit, so the fast manifest converts it once (``manifest._struct``)."""
        c = self.constraints  # the values of c.snapshot(), without building it every tick
        row = c.table
        values = (
            float(c.interdiction_p),
            int(row.latency_ticks),
            float(row.fuel_leak_pct_per_tick),
            float(row.speed_limit_factor),
        )
        key = (_F64X3.pack(values[0], values[2], values[3]), values[1])  # -0.0 is not 0.0
        last = self._constraints_part
        if last is None or last[0] != key:
            last = self._constraints_part = (
                key,
                ActiveConstraints(
                    interdiction_rate=values[0],
                    latency_ticks=values[1],
                    fuel_leak_pct_per_tick=values[2],
                    speed_limit_factor=values[3],
                ),
            )
        return last[1]

    def _fleet(
        self, physical: list[VehicleState], before: Mapping[str, VehicleState] | None = None
    ) -> FleetStates:
        """Every entity's state: the backend's vehicles, then the followers on the trail.

        A follower out of fuel stays where it stopped, at rest (the trail moves on without it).
        """
        phys = dict(zip(self.physical_ids, physical, strict=True))
        rows = getattr(physical, "rows", None)
        trail = self._convoy
        if trail is None:
            return FleetStates(phys, rows=rows)
        cols = trail.follower_columns()
        ids = self._follower_ids
        if isinstance(before, FleetStates) and before.columns is not None:
            # The logistics registered every entity in this order (see __init__).
            stopped = self.logistics.disabled()[self.n_physical :]
            cols = cols.stopped(stopped, before.columns)
        return FleetStates(phys, ids, cols, trail, rows)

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
        env = self._environment_values(tick)
        if not (self.fast_manifest if fast is None else fast):
            return pydantic_manifest(cols, **self._manifest_fields(tick, EnvironmentState(**env)))
        try:  # the environment's struct is validated with the rest, from the message's bytes
            made = icd_fast.struct_type(EnvironmentState)(**env)
            manifest, self.manifest_bytes = fast_manifest(cols, **self._manifest_fields(tick, made))
        except Exception:
            EnvironmentState(**env)  # a bad environment: the model's error, first, as before
            raise
        return manifest

    def _manifest_fields(self, tick: int, environment: Any) -> dict[str, Any]:
        """The manifest's fields but its vehicles: ``extra`` (the goal marker, a rendezvous's
        depots and threats) and the message's other fields (``environment`` given)."""
        extra = (self._goal_entity,)
        fields = {
            "scenario_id": self.config.scenario_id,
            "tick": tick,
            "sim_time_s": float(tick * self.dt_s),
            "world_bounds": self.bounds,
            "environment": environment,
            "constraints": self._active_constraints(),
        }
        if self.rendezvous is not None:  # the depots and threats
            extra += self.rendezvous.entities()
        return {"extra": extra, **fields}

    def close(self) -> None:
        """Release the backend."""
        self.backend.close()

    def service_counts(self) -> dict[str, int]:
        """SERVICE trial outcomes of the first vehicle: ``{"success", "denial", "latency"}``."""
        return dict(self.units[0].services)

    def service_sequence(self) -> list[str]:
        """The lead's SERVICE outcomes in order (``"success"``, ``"denial"``, ``"latency"``)."""
        first = self.units[0].id
        return [
            ServiceOutcome(e.outcome).value.lower()
            for e in self.logistics.log
            if e.entity_id == first and e.kind == "SERVICE" and e.outcome is not None
        ]

    def summary_fields(self) -> dict[str, Any]:
        """Episode figures so far (the kernel part of the episode summary)."""
        return {
            "outcome": self.outcome.value if self.outcome else None,
            "reason": self.outcome_reason,
            "ticks": self.tick,
            "fuel_on_arrival_pct": self.arrival_fuel_pct,
            "final_fuel_pct": self.logistics.state(self.units[0].id).fuel_pct,
            "distance_m": self.distance_m,
            "service": self.service_counts(),
            "sut_fault": self.sut_fault,
            "hull_collisions": self.hull_collisions,
            "mean_slip": self.mean_slip,
            "vehicles": self.vehicle_summaries() if self.config.fleet.active else None,
            "fuel_balance": self.fuel_balance(),
            "depots": self.rendezvous.depot_stocks() if self.rendezvous is not None else None,
            "rendezvous_waits_s": (
                tuple(self.rendezvous.waits_s) if self.rendezvous is not None else None
            ),
            "logistics_orders": (
                self.rendezvous.order_counts() if self.rendezvous is not None else None
            ),
            "weather": self.weather.summary() if self.weather is not None else None,
        }

    def fuel_balance(self) -> dict[str, float] | None:
        """The fuel ledger of a rendezvous episode (start, burnt, transferred, lost, end), or
        None under the paper's trial (it creates fuel at each delivery)."""
        if self.rendezvous is None:
            return None
        return self.rendezvous.balance(math.fsum(u.burn_total_pct for u in self.units))

    def vehicle_summaries(self) -> list[dict[str, Any]]:
        """Each unit's line of the summary, with its final fuel (and, in a rendezvous
        episode, its time seen by a threat)."""
        rows = [
            {**u.summary(), "final_fuel_pct": self.logistics.state(u.id).fuel_pct}
            for u in self.units
        ]
        if self.rendezvous is not None:
            for row in rows:
                row["exposure_s"] = self.rendezvous.exposure_s[row["id"]]
        return rows
