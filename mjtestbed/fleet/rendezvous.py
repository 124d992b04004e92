"""Resupply as physics (``resupply.model = "rendezvous"``): tankers, depots, transfers, threats.

One :class:`Rendezvous` per kernel world. Each tick, at the commands (stage 2), the logistics
planner reads the world's :class:`~mjtestbed.sut.logistics_protocol.LogisticsView` and answers
with orders, which :meth:`Rendezvous.execute` carries out or refuses; then the kernel asks
for the tankers' drives and which units stand still for a transfer. After the burn (stage 6)
it hands over the requests of the tick and runs the services:

- a **request** of a unit waits for the planner, which sees it at the next tick's commands
  (the built-in ``nearest``: the nearest tanker free with cargo, dispatched at once on the
  shortest route to where the unit stands; ``covered``: see
  :mod:`mjtestbed.fleet.logistics_planners`; ``external``: a lockstep SUT). A dispatched
  tanker's customer holds (RESUPPLYING) until it is served; a denied one gets a DENIAL, with
  the cooldown;
- a **transfer** runs while the tanker and its customer stand within ``radius_m`` of each other,
  both slower than 0.2 m/s, at ``transfer_pct_per_s``, until the customer's tank is at
  ``logistics.refill_fuel_pct`` or the cargo is down to the dispatch's ``keep_pct``. It is a
  SUCCESS when it began within ``on_time_s`` of the request, else a LATENCY; the tanker then
  drives back to its depot;
- a tanker runs on its cargo (what it burns is pumped from its cargo into its tank each
  tick); at its depot (within ``radius_m``, stopped, the depot open) it loads from its stock;
- a **threat** (``targets = "all"``; ``"supply"``: tankers only) that sees a vehicle (line of
  sight within its radius, :mod:`mjtestbed.sensing`) interdicts it with probability
  ``1 - exp(-hazard_per_s * dt)`` per tick of exposure, drawn from the world's own threat
  stream; an interdicted vehicle stops for good (IMMOBILIZED, its reason says by what), a
  tanker's cargo is lost, and a customer whose tanker was lost gets a DENIAL.

Fuel moves only between tanks and stores (:mod:`mjtestbed.logistics.stores`), so the episode's
:meth:`Rendezvous.balance` closes: start = end + burnt + lost.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mjtestbed.enums import EpisodeOutcome, OperationalStatus, ServiceOutcome, TerrainClass
from mjtestbed.errors import ConfigError
from mjtestbed.fleet.resupply import ResupplyConfig, ThreatConfig
from mjtestbed.fleet.units import Unit, cell_of, check_ground
from mjtestbed.icd import EntityKind, EntityState
from mjtestbed.logistics.manager import LogisticsEvent, LogisticsManager
from mjtestbed.logistics.stores import FuelStores, Store, fuel_balance
from mjtestbed.sensing import SensorParams, visible_entities
from mjtestbed.sut.logistics_protocol import (
    Deny,
    DepotView,
    Dispatch,
    Hold,
    LogisticsStart,
    LogisticsView,
    Refusal,
    RequestView,
    Restock,
    Route,
    TankerView,
    ThreatView,
    parse_order,
)
from mjtestbed.sut.planning import PlanningError, PurePursuit, geometric_costs, plan_route

DEPOT_STREAM = 18
"""Spawn-key head of the depots' streams: depot ``j`` draws from ``SeedSequence(seed,
spawn_key=(18, j))``."""
THREAT_STREAM = 17
"""Spawn-key head of a world's threat stream: ``SeedSequence(seed, spawn_key=(17,))``."""
THREAT_PLACE_STREAM = 19
"""Spawn-key head of the sampled threats' places: threat ``j`` draws from ``SeedSequence(seed,
spawn_key=(19, j))``."""
CREEP_MPS = 1.0
"""A tanker's least forward speed while it follows a route, m/s."""
STOPPED_MPS = 0.2
"""A vehicle slower than this stands still for a transfer, m/s."""
WALK_ARRIVE_M = 2.0
"""A unit walked to its rendezvous point is there within this distance, m."""
IDLE, OUTBOUND, TRANSFER, HOMEBOUND, MOVING, HELD = (
    "idle",
    "outbound",
    "transfer",
    "homebound",
    "moving",
    "held",
)
DISPATCHABLE = (IDLE, HOMEBOUND, MOVING, HELD)
"""The states in which a tanker without a customer may be dispatched."""


@dataclass
class Tanker:
    """A tanker's job: its depots, its state and the customer it serves."""

    unit: Unit
    home: str
    base: str = ""  # the depot it loads at and returns to (home, or a restock's)
    state: str = IDLE
    customer: Unit | None = None
    route: PurePursuit | None = None
    route_cost: str = "shortest"
    meet: tuple[float, float] | None = None  # where it meets its customer
    keep_pct: float = 0.0
    requested: int = 0
    started: int | None = None


@dataclass
class Request:
    """A unit's request for fuel that waits for the planner."""

    customer: Unit
    tick: int
    refused: list[str] = field(default_factory=list)  # tankers refused for it (no route)


class RoutePlanner:
    """Routes on a world's classes: ``shortest`` (cost per metre, with a clearance) or
    ``covered`` (plus ``exposure_weight`` per metre of ground a known threat sees).

    Plans are memoised for the tick (:meth:`new_tick`), so a planner that checks a route and
    the dispatch that drives it plan once.
    """

    def __init__(self, scenario: Any, exposure_weight: float, exposed: Any) -> None:
        self.heightmap = scenario.heightmap
        self._weight = exposure_weight
        self._exposed = exposed  # a callable giving the exposure grid (None: no threats)
        self.reclassify(scenario.analysis.classes)

    def reclassify(self, classes: np.ndarray) -> None:
        """Route on these classes from now on (weather changed them): the costs and plans go."""
        self.classes = classes
        self._fallback = geometric_costs(classes)
        cell = self.heightmap.cell_size_m
        self._costs = {"shortest": geometric_costs(classes, cell, clearance_m=1.5)}
        self._memo: dict[tuple[Any, ...], np.ndarray | None] = {}

    @property
    def exposed(self) -> np.ndarray | None:
        """The cells a known threat sees, or None without threats."""
        return self._exposed()

    def costs(self, kind: str) -> np.ndarray:
        """The cost grid of ``kind``."""
        if kind not in self._costs:
            base, seen = self._costs["shortest"], self.exposed
            self._costs[kind] = (
                base if seen is None else np.where(seen, base * (1.0 + self._weight), base)
            )
        return self._costs[kind]

    def forget(self, kind: str) -> None:
        """Drop the ``kind`` cost grid (its inputs changed: a new threat) and the plans."""
        self._costs.pop(kind, None)
        self._memo.clear()

    def new_tick(self) -> None:
        """Forget the plans of the last tick (the vehicles moved)."""
        self._memo.clear()

    def plan(self, start: Any, goal: Any, kind: str = "shortest") -> np.ndarray | None:
        """Waypoints from ``start`` to ``goal`` on the ``kind`` costs, or None (no route)."""
        key = (float(start[0]), float(start[1]), float(goal[0]), float(goal[1]), kind)
        if key not in self._memo:
            try:
                self._memo[key] = plan_route(
                    self.heightmap,
                    self.costs(kind),
                    key[:2],
                    key[2:4],
                    fallback_costs=self._fallback,
                )
            except PlanningError:
                self._memo[key] = None
        return self._memo[key]

    def passable(self, xy: Any) -> bool:
        """Whether ``xy`` is on the map and its cell is not NO_GO."""
        ex0, ey0, ex1, ey1 = self.heightmap.extent_m
        x, y = float(xy[0]), float(xy[1])
        if not (ex0 <= x <= ex1 and ey0 <= y <= ey1):
            return False
        return self.classes[cell_of(self.heightmap, (x, y))] != TerrainClass.NO_GO


class OrderRefused(ValueError):
    """An order breaks a rule (the message names the field and the rule)."""


class Rendezvous:
    """One world's physical resupply.

    Args:
        config: the ``[resupply]`` section (``model = "rendezvous"``).
        units: the world's units (tankers among them); tankers are placed at their depot.
        scenario: the world's scenario (terrain, classes, seed).
        logistics: the world's logistics (the tanks).
        dt_s: the tick, s.
        refill_pct: a customer is served up to this fuel share, %.
        cooldown_ticks: ticks a DENIAL keeps a unit from asking again.
        max_speed_mps, max_yaw_rate_rps: the tankers' command limits.
        time_of_day_h: local time at tick 0 (depot opening hours), h.
        spacing_m: the fleet's gap (tankers of one depot stand this far apart), m.

    Raises:
        ConfigError: a tanker's home is not a depot, or a depot stands where a vehicle cannot.
    """

    def __init__(
        self,
        config: ResupplyConfig,
        units: list[Unit],
        scenario: Any,
        logistics: LogisticsManager,
        *,
        dt_s: float,
        refill_pct: float,
        cooldown_ticks: int,
        max_speed_mps: float,
        max_yaw_rate_rps: float,
        time_of_day_h: float,
        spacing_m: float,
        discovery: SensorParams | None = None,
    ) -> None:
        from mjtestbed.fleet.logistics_planners import make_logistics_planner

        self.config, self.scenario, self.logistics = config, scenario, logistics
        self.dt_s, self.refill_pct, self.cooldown_ticks = dt_s, refill_pct, cooldown_ticks
        self.max_speed, self.max_yaw = max_speed_mps, max_yaw_rate_rps
        self.time_of_day_h = time_of_day_h
        self.units = units
        self.stores = FuelStores()
        depots = {d.id: d for d in config.depots}
        self.depot_xy = {
            d.id: place_depot(d, i, scenario, spacing_m) for i, d in enumerate(config.depots)
        }
        for d in config.depots:
            self.stores.add(Store(d.id, "depot", d.stock_pct, rate_pct_per_s=d.pump_pct_per_s))
        self._stock0 = {d.id: float(d.stock_pct) for d in config.depots}
        self._hours = {d.id: d.open_h for d in config.depots}
        self.tankers: list[Tanker] = []
        at_depot: dict[str, int] = {}
        for u in units:
            if u.role != "tanker":
                continue
            if u.home not in depots:
                raise ConfigError(
                    f"unit {u.id!r}: home={u.home!r} is not one of resupply.depots {sorted(depots)}"
                )
            x, y = self.depot_xy[u.home]
            k = at_depot.get(u.home, 0)
            at_depot[u.home] = k + 1
            if k:  # the k-th tanker of a depot stands k gaps east of it
                x += k * spacing_m
                check_ground(scenario, (x, y), f"unit {u.id!r}: tanker {k + 1} of {u.home!r}")
            sx, sy = scenario.start_xy  # it faces where its customers come from
            u.start, u.goal_xy = (x, y, math.atan2(sy - y, sx - x)), self.depot_xy[u.home]
            self.stores.add(
                Store(
                    u.id,
                    "cargo",
                    u.cargo_pct,
                    capacity_pct=u.cargo_pct,
                    rate_pct_per_s=config.transfer_pct_per_s,
                )
            )
            self.tankers.append(Tanker(u, u.home, base=u.home))
        self._by_id = {t.unit.id: t for t in self.tankers}
        self._rng = np.random.default_rng(
            np.random.SeedSequence(scenario.streams.seed, spawn_key=(THREAT_STREAM,))
        )
        self.threats: list[ThreatConfig] = []  # the configured ones, then those events place
        self.threat_xy: list[tuple[float, float]] = []
        self._sensors: list[SensorParams] = []
        # With partial observability the planner knows a threat once a vehicle has seen it (or
        # it has fired); otherwise it knows every threat from the start.
        self._discovery = discovery
        self.known: list[bool] = []
        self._exposed: np.ndarray | None = None  # the exposure map, made when first asked
        for j, t in enumerate(config.threats):
            self._place(t, place_threat(t, j, scenario))
        self.routes = RoutePlanner(scenario, config.exposure_weight, lambda: self.exposed)
        self.planner = make_logistics_planner(config, self.routes)  # None: external
        self.pending: list[Request] = []
        self.refusals: list[Refusal] = []  # of the last orders (the next view shows them)
        self.refusals_by_op: Counter[str] = Counter()
        self.orders_given = 0
        # a customer's walk to its rendezvous point: its route and end point
        self._rv: dict[str, tuple[PurePursuit, tuple[float, float]]] = {}
        self.waits_s: list[float] = []  # each served request: request to transfer start, s
        self._exposure_ticks: dict[str, int] = {u.id: 0 for u in self.units}  # seen by a threat
        self._waiting: dict[str, Tanker | None] = {}  # customer id -> its tanker
        self.start_total_pct = self._tanks() + self.stores.total()

    def _place(self, threat: ThreatConfig, xy: tuple[float, float]) -> None:
        self.threats.append(threat)
        self.threat_xy.append(xy)
        self.known.append(self._discovery is None)
        self._sensors.append(
            SensorParams(
                sensor_height_m=threat.height_m,
                target_height_m=self.config.target_height_m,
                max_range_m=threat.radius_m,
            )
        )
        self._exposed = None  # the exposure map and the covered costs follow it

    def reclassify(self, scenario: Any) -> None:
        """Weather changed the world's classes: the tankers route on ``scenario``'s from now."""
        self.scenario = scenario
        self.routes.reclassify(scenario.analysis.classes)

    def add_threat(self, event_id: int, xy: tuple[float, float], radius_m: float) -> ThreatConfig:
        """A threat an event placed (a ``THREAT_VECTOR`` event with ``position_m`` and
        ``radius_m``): id ``event-<event_id>``, lethality ``event_hazard_per_s``, interdicting
        from this tick on; the planners know it from the next view."""
        where = (float(xy[0]), float(xy[1]))
        threat = ThreatConfig(
            id=f"event-{event_id}",
            xy=where,
            radius_m=float(radius_m),
            hazard_per_s=self.config.event_hazard_per_s,
            targets=self.config.event_targets,
        )
        self._place(threat, where)
        self.known[-1] = True  # reported: the planner knows it, observed or not
        self.routes.forget("covered")
        return threat

    @property
    def exposed(self) -> np.ndarray | None:
        """The cells a known threat sees (made when first asked after a change), or None
        without a known threat."""
        if any(self.known) and self._exposed is None:
            known = [j for j, k in enumerate(self.known) if k]
            self._exposed = exposure_grid(
                self.scenario.heightmap,
                [self.threat_xy[j] for j in known],
                [self._sensors[j] for j in known],
            )
        return self._exposed

    def _learn(self, j: int) -> None:
        """The planner learns threat ``j``: its exposure map and covered routes follow."""
        if not self.known[j]:
            self.known[j] = True
            self._exposed = None
            self.routes.forget("covered")

    def discover(self, states: Any, visibility: Any = None) -> None:
        """With partial observability: the threats a live vehicle of the fleet sees now (line
        of sight, the kernel's sensor, ``visibility`` the environment's) become known."""
        if self._discovery is None or all(self.known):
            return
        unknown = [j for j, k in enumerate(self.known) if not k]
        hm = self.scenario.heightmap
        where = np.array([(*self.threat_xy[j], 0.0) for j in unknown], np.float64)
        for u in self.units:
            if u.outcome is not None or not unknown:
                continue
            seen = visible_entities(hm, states[u.id].position_m, where, self._discovery, visibility)
            for j in [j for j, s in zip(unknown, seen.tolist(), strict=True) if s]:
                self._learn(j)
            unknown = [j for j in unknown if not self.known[j]]
            where = np.array([(*self.threat_xy[j], 0.0) for j in unknown], np.float64)

    # -------------------------------------------------------------------- the planner (stage 2)
    def start(self, states: Any) -> LogisticsStart:
        """What an external planner is told at the episode start."""
        c = self.config
        return LogisticsStart(
            radius_m=float(c.radius_m),
            transfer_pct_per_s=float(c.transfer_pct_per_s),
            on_time_s=float(c.on_time_s),
            refill_pct=float(self.refill_pct),
            exposure_weight=float(c.exposure_weight),
            view=self.view(0, states),
        )

    def view(self, tick: int, states: Any) -> LogisticsView:
        """What the planner is told at the commands of ``tick``."""
        self.pending = [r for r in self.pending if r.customer.outcome is None]
        requests = []
        for r in self.pending:
            u, st = r.customer, states[r.customer.id]
            here = _xy(st.position_m)
            requests.append(
                RequestView(
                    customer=u.id,
                    tick=r.tick,
                    position_xy=here,
                    goal_xy=_xy(u.goal_xy) if u.goal_xy is not None else here,
                    fuel_pct=float(self.logistics.fuel_pct(u.id)),
                    refused_tankers=tuple(r.refused),
                )
            )
        tankers = [
            TankerView(
                id=t.unit.id,
                state=t.state,
                customer=t.customer.id if t.customer is not None else None,
                position_xy=_xy(states[t.unit.id].position_m),
                cargo_pct=float(self.stores.amount(t.unit.id)),
                fuel_pct=float(self.logistics.fuel_pct(t.unit.id)),
                home=t.home,
                base=t.base,
                lost=t.unit.outcome is not None,
                disabled=self.logistics.status(t.unit.id) is OperationalStatus.DISABLED,
            )
            for t in self.tankers
        ]
        depots = [
            DepotView(
                id=d,
                xy=_xy(xy),
                stock_pct=float(self.stores.amount(d)),
                open=self._open(d, tick),
            )
            for d, xy in self.depot_xy.items()
        ]
        threats = [
            ThreatView(
                id=t.id,
                xy=_xy(xy),
                radius_m=float(t.radius_m),
                hazard_per_s=float(t.hazard_per_s),
                targets=t.targets,
            )
            for t, xy, known in zip(self.threats, self.threat_xy, self.known, strict=True)
            if known
        ]
        return LogisticsView(
            requests=tuple(requests),
            tankers=tuple(tankers),
            depots=tuple(depots),
            threats=tuple(threats),
            refusals=tuple(self.refusals),
        )

    def plan(self, tick: int, states: Any, orders: Any = None) -> None:
        """The planner's turn at the commands of ``tick``: the built-in planner's orders for
        the view, or ``orders`` (an external planner's, as JSON objects), carried out."""
        self.routes.new_tick()
        if self.planner is not None:  # the built-ins answer requests: no view without one
            orders = self.planner.orders(self.view(tick, states)) if self.pending else ()
        self.execute(orders or (), tick, states)

    def execute(self, orders: Any, tick: int, states: Any) -> list[Refusal]:
        """Carry out ``orders`` in turn (order models or JSON objects); the refusals."""
        self.refusals = []
        for i, raw in enumerate(orders):
            self.orders_given += 1
            order = raw if not isinstance(raw, dict) else parse_order(tick, i, raw)
            if isinstance(order, Refusal):
                self._refuse(order)
                continue
            try:
                self._apply(order, tick, states)
            except OrderRefused as why:
                self._refuse(Refusal(tick=tick, index=i, op=order.op, reason=str(why)))
        return self.refusals

    def _refuse(self, refusal: Refusal) -> None:
        self.refusals.append(refusal)
        self.refusals_by_op[refusal.op or "?"] += 1

    def _apply(self, order: Any, tick: int, states: Any) -> None:
        if isinstance(order, Dispatch):
            self._dispatch(order, tick, states)
        elif isinstance(order, Deny):
            req = self._request(order.customer)
            self.pending.remove(req)
            self.logistics.note_service(
                req.customer.id,
                tick,
                ServiceOutcome.DENIAL,
                order.reason,
                cooldown_ticks=self.cooldown_ticks,
            )
        elif isinstance(order, Route):
            t = self._tanker(order.tanker)
            if t.state == TRANSFER:
                raise OrderRefused(f"tanker: {t.unit.id!r} is pumping to {t.customer.id!r}")  # type: ignore[union-attr]
            points = [self._ground("waypoints", p) for p in order.waypoints]
            here = _xy(states[t.unit.id].position_m)
            if t.customer is not None:
                t.route, t.state = self._pursuit([here, *points, t.meet]), OUTBOUND
            else:
                t.route, t.state = self._pursuit([here, *points]), MOVING
        elif isinstance(order, Hold):
            t = self._tanker(order.tanker)
            if t.state == TRANSFER:
                raise OrderRefused(f"tanker: {t.unit.id!r} is pumping to {t.customer.id!r}")  # type: ignore[union-attr]
            t.state = HELD
        elif isinstance(order, Restock):
            t = self._tanker(order.tanker)
            if t.customer is not None:
                raise OrderRefused(
                    f"tanker: {t.unit.id!r} serves {t.customer.id!r}; restock after the transfer"
                )
            depot = order.depot if order.depot is not None else t.home
            if depot not in self.depot_xy:
                raise OrderRefused(f"depot: {depot!r} is not one of {sorted(self.depot_xy)}")
            if self.stores.amount(depot) <= 0.0:
                raise OrderRefused(f"depot: {depot!r} is empty (stock 0 %)")
            route = self._route(states[t.unit.id].position_m, self.depot_xy[depot], t.route_cost)
            if route is None:
                raise OrderRefused(f"depot: no route for tanker {t.unit.id!r} to {depot!r}")
            t.base, t.route, t.state = depot, route, HOMEBOUND

    def _dispatch(self, order: Dispatch, tick: int, states: Any) -> None:
        t = self._tanker(order.tanker)
        if t.customer is not None:
            raise OrderRefused(f"tanker: {t.unit.id!r} already serves {t.customer.id!r}")
        req = self._request(order.customer)
        cargo = self.stores.amount(t.unit.id)
        if cargo <= order.keep_pct:
            raise OrderRefused(
                f"tanker: {t.unit.id!r} carries {cargo:.1f} % and keeps keep_pct="
                f"{order.keep_pct:g} %: it has nothing to give"
            )
        u = req.customer
        here = _xy(states[u.id].position_m)
        meet = (
            here
            if order.rendezvous_xy is None
            else self._ground("rendezvous_xy", order.rendezvous_xy)
        )
        start = _xy(states[t.unit.id].position_m)
        if order.waypoints is not None:
            points = [self._ground("waypoints", p) for p in order.waypoints]
            route = self._pursuit([start, *points, meet])
        else:
            route = self._route(start, meet, order.route)
            if route is None:
                req.refused.append(t.unit.id)
                raise OrderRefused(
                    f"tanker: no {order.route} route for {t.unit.id!r} to {meet} on the classes"
                )
        walk = None
        if order.rendezvous_xy is not None and math.dist(here, meet) > WALK_ARRIVE_M:
            walk = self._route(here, meet, order.route, arrive_m=WALK_ARRIVE_M)
            if walk is None:
                raise OrderRefused(f"rendezvous_xy: no route for {u.id!r} from {here} to {meet}")
        self.pending.remove(req)
        t.state, t.customer, t.route, t.requested = OUTBOUND, u, route, req.tick
        t.meet, t.keep_pct, t.route_cost = meet, float(order.keep_pct), order.route
        self._waiting[u.id] = t
        if walk is not None:
            self._rv[u.id] = (walk, meet)
        self.logistics.hold(u.id, tick, f"waiting on tanker {t.unit.id}")

    def _tanker(self, tid: str) -> Tanker:
        """The tanker ``tid`` that an order may move (known, not lost, not DISABLED)."""
        t = self._by_id.get(tid)
        if t is None:
            raise OrderRefused(f"tanker: {tid!r} is not one of the tankers {sorted(self._by_id)}")
        if t.unit.outcome is not None:
            raise OrderRefused(f"tanker: {tid!r} is lost ({t.unit.reason})")
        if self.logistics.status(tid) is OperationalStatus.DISABLED:
            raise OrderRefused(f"tanker: {tid!r} is DISABLED (its own tank ran dry)")
        return t

    def _request(self, customer: str) -> Request:
        for r in self.pending:
            if r.customer.id == customer:
                return r
        waiting = [r.customer.id for r in self.pending]
        raise OrderRefused(f"customer: {customer!r} has no request waiting (waiting: {waiting})")

    def _ground(self, name: str, xy: Any) -> tuple[float, float]:
        if not self.routes.passable(xy):
            raise OrderRefused(f"{name}: ({xy[0]:g}, {xy[1]:g}) is off the map or on NO_GO ground")
        return float(xy[0]), float(xy[1])

    def _pursuit(self, points: list[Any], arrive_m: float | None = None) -> PurePursuit:
        arrive = self.config.radius_m if arrive_m is None else arrive_m
        return PurePursuit(
            np.asarray(points, np.float64), self.max_speed, self.max_yaw, goal_radius_m=arrive
        )

    # -------------------------------------------------------------------- commands (stage 2)
    def holds(self, u: Unit) -> bool:
        """Whether the planner drives ``u`` this tick (:meth:`customer_command`) instead of its
        SUT: a customer waits for its tanker (first walking to its rendezvous point)."""
        return u.id in self._waiting

    def customer_command(self, u: Unit, states: Any) -> tuple[float, float]:
        """The drive of a unit that waits for its tanker: to its rendezvous point, else a stop
        where it stands."""
        rv = self._rv.get(u.id)
        if rv is None:
            return (0.0, 0.0)
        route, point = rv
        st = states[u.id]
        x, y = st.position_m[0], st.position_m[1]
        if math.dist((x, y), point) <= WALK_ARRIVE_M:
            del self._rv[u.id]  # there: it waits
            return (0.0, 0.0)
        fwd, yaw = route.command(x, y, st.yaw_rad)
        return (max(fwd, CREEP_MPS), yaw)

    def tanker_command(self, t: Tanker, states: Any) -> tuple[float, float]:
        """The drive of a tanker this tick (its route, or a stop)."""
        u = t.unit
        if u.outcome is not None or self.logistics.status(u.id) is OperationalStatus.DISABLED:
            return (0.0, 0.0)
        st = states[u.id]
        x, y = st.position_m[0], st.position_m[1]
        if t.state in (OUTBOUND, HOMEBOUND, MOVING) and t.route is not None:
            if t.state == OUTBOUND and self._near(st, states[t.customer.id]):  # type: ignore[union-attr]
                t.state, t.started = TRANSFER, None
                return (0.0, 0.0)
            if (
                t.state == HOMEBOUND
                and math.dist((x, y), self.depot_xy[t.base]) <= self.config.radius_m
            ):
                t.state, t.route = IDLE, None
                return (0.0, 0.0)
            if t.state == MOVING and math.dist((x, y), t.route.route[-1]) <= self.config.radius_m:
                t.state, t.route = IDLE, None
                return (0.0, 0.0)
            fwd, yaw = t.route.command(x, y, st.yaw_rad)
            # A tanker turns on an arc, not on the spot: a long turn in place would read as
            # immobilised (commanded to move, going nowhere).
            return (max(fwd, CREEP_MPS), yaw)
        return (0.0, 0.0)

    def commands(self, states: Any) -> dict[str, tuple[float, float]]:
        """Every tanker's drive this tick, by unit id."""
        return {t.unit.id: self.tanker_command(t, states) for t in self.tankers}

    # -------------------------------------------------------------------- services (stage 6)
    def request(self, u: Unit, tick: int, states: Any) -> LogisticsEvent | None:
        """A unit asks for fuel: its request waits for the planner (at the next commands)."""
        why = self.logistics.rejection(u.id, tick)
        if why is None and any(r.customer is u for r in self.pending):
            why = "a request is already with the logistics planner"
        if why is not None:
            return self.logistics.reject(u.id, tick, why)
        self.pending.append(Request(u, tick))
        return None

    def step(self, tick: int, states: Any) -> None:
        """Transfers, depot loading and threats of this tick (after the burn); what happened
        is in the logistics log."""
        for t in self.tankers:
            self._own_fuel(t, tick)
            self._serve(t, tick, states)
            self._load(t, tick, states)
        self._threats(tick, states)

    def _serve(self, t: Tanker, tick: int, states: Any) -> list[LogisticsEvent]:
        c = t.customer
        if c is None:
            return []
        lost = t.unit.outcome is not None or (
            self.logistics.status(t.unit.id) is OperationalStatus.DISABLED
        )
        if lost or c.outcome is not None:
            why = f"tanker {t.unit.id} was lost" if lost else f"{c.id} ended before the transfer"
            return self._finish(t, tick, ServiceOutcome.DENIAL, why, states)
        if t.state != TRANSFER:
            return []
        ts, cs = states[t.unit.id], states[c.id]
        if not (self._near(ts, cs) and ts.speed_mps < STOPPED_MPS and cs.speed_mps < STOPPED_MPS):
            return []
        if t.started is None:
            t.started = tick
            self.waits_s.append((tick - t.requested) * self.dt_s)
        keep = t.keep_pct
        want = self.refill_pct - self.logistics.fuel_pct(c.id)
        if keep:
            want = min(want, max(0.0, self.stores.amount(t.unit.id) - keep))
        taken = self.stores.draw(t.unit.id, want, self.dt_s, self.config.transfer_pct_per_s)
        put = self.logistics.add_fuel(c.id, taken, tick, f"from tanker {t.unit.id}")
        if put < taken:
            self.stores.put_back(t.unit.id, taken - put)
        full = self.logistics.fuel_pct(c.id) >= self.refill_pct - 1e-9
        if not (full or self.stores.amount(t.unit.id) <= keep):
            return []
        late = (t.started - t.requested) * self.dt_s > self.config.on_time_s
        outcome = ServiceOutcome.LATENCY if late else ServiceOutcome.SUCCESS
        return self._finish(
            t,
            tick,
            outcome,
            f"served by tanker {t.unit.id}: asked at tick {t.requested}, transfer from tick "
            f"{t.started}",
            states,
        )

    def _finish(
        self, t: Tanker, tick: int, outcome: ServiceOutcome, why: str, states: Any
    ) -> list[LogisticsEvent]:
        c = t.customer
        assert c is not None
        self._waiting.pop(c.id, None)
        self._rv.pop(c.id, None)
        t.customer, t.meet, t.keep_pct = None, None, 0.0
        entries = []
        if self.logistics.status(c.id) is not OperationalStatus.DISABLED:
            self.logistics.release(c.id, tick, f"{why}")
        entries.append(
            self.logistics.note_service(
                c.id,
                tick,
                outcome,
                why,
                cooldown_ticks=self.cooldown_ticks if outcome is ServiceOutcome.DENIAL else 0,
            )
        )
        t.state, t.route = IDLE, None
        if t.unit.outcome is None:
            here = states[t.unit.id].position_m
            t.route = self._route(here, self.depot_xy[t.base], t.route_cost)
            if t.route is not None:
                t.state = HOMEBOUND
        return entries

    def _own_fuel(self, t: Tanker, tick: int) -> None:
        """A tanker runs on its cargo: what it burnt is pumped from its cargo into its tank."""
        u = t.unit
        if u.outcome is not None or self.logistics.status(u.id) is OperationalStatus.DISABLED:
            return
        want = self.refill_pct - self.logistics.fuel_pct(u.id)
        if want > 0.0:
            taken = self.stores.draw(u.id, want, self.dt_s, math.inf)
            put = self.logistics.add_fuel(u.id, taken, tick, "from its own cargo")
            if put < taken:
                self.stores.put_back(u.id, taken - put)

    def _load(self, t: Tanker, tick: int, states: Any) -> None:
        u = t.unit
        if t.state != IDLE or u.outcome is not None or not self._open(t.base, tick):
            return
        st = states[u.id]
        if math.dist(st.position_m[:2], self.depot_xy[t.base]) > self.config.radius_m:
            return
        if st.speed_mps >= STOPPED_MPS:
            return
        self.stores.move(t.base, u.id, self.stores.stores[u.id].room(), self.dt_s)

    def _threats(self, tick: int, states: Any) -> None:
        """Each threat's sight of the live vehicles this tick: the exposure it adds, and the
        interdictions its hazard draws."""
        alive = [u for u in self.units if u.outcome is None]
        if not self.threats or not alive:
            return
        xyz = np.array([states[u.id].position_m for u in alive], np.float64)
        hm = self.scenario.heightmap
        seen_any = np.zeros(len(alive), bool)
        for j, (threat, where, sensor) in enumerate(
            zip(self.threats, self.threat_xy, self._sensors, strict=True)
        ):
            seen = visible_entities(hm, np.asarray(where, np.float64), xyz, sensor)
            seen_any |= seen
            p = 1.0 - math.exp(-threat.hazard_per_s * self.dt_s)
            for u, exposed in zip(alive, seen.tolist(), strict=True):
                if not exposed or u.outcome is not None:
                    continue
                if threat.targets == "supply" and u.role != "tanker":
                    continue
                if self._rng.random() < p:
                    self._learn(j)  # it has fired: the planner knows it from now on
                    u.end(
                        EpisodeOutcome.IMMOBILIZED,
                        f"interdicted by threat {threat.id} at tick {tick}",
                        tick,
                    )
                    u.interdicted = True
                    if u.role == "tanker":
                        self.stores.lose(u.id)
        for u, seen in zip(alive, seen_any.tolist(), strict=True):
            self._exposure_ticks[u.id] += seen

    @property
    def exposure_s(self) -> dict[str, float]:
        """Each unit's time seen by a threat (line of sight within its radius) so far, s."""
        return {uid: n * self.dt_s for uid, n in self._exposure_ticks.items()}

    def tanker_routes(self) -> dict[str, np.ndarray | None]:
        """Each tanker's route now (its waypoints, an (n, 2) array of x y in m: the same array
        while the route is the same), or None while it has none."""
        return {t.unit.id: None if t.route is None else t.route.route for t in self.tankers}

    # -------------------------------------------------------------------- results
    def balance(self, burnt_pct: float) -> dict[str, float]:
        """The episode's fuel ledger (:func:`~mjtestbed.logistics.stores.fuel_balance`)."""
        return fuel_balance(self.start_total_pct, burnt_pct, self.stores, self._tanks())

    def depot_stocks(self) -> dict[str, float]:
        """Each depot's stock now, %."""
        return {d: self.stores.amount(d) for d in self.depot_xy}

    def entities(self) -> tuple[EntityState, ...]:
        """The manifest's entities of the supply: each depot (``SUPPLY_DEPOT``; its
        ``fuel_pct`` is its stock as a share of its stock at the start) and each threat
        (``THREAT``), standing on the terrain."""
        hm = self.scenario.heightmap
        out = []
        for d, (x, y) in self.depot_xy.items():
            full = self._stock0[d]
            share = 100.0 * self.stores.amount(d) / full if full > 0.0 else 0.0
            out.append(
                EntityState(
                    id=d,
                    kind=EntityKind.SUPPLY_DEPOT,
                    position_m=(x, y, float(hm.elevation_at(x, y))),
                    fuel_pct=min(100.0, max(0.0, share)),
                )
            )
        for t, (x, y) in zip(self.threats, self.threat_xy, strict=True):
            out.append(
                EntityState(
                    id=t.id,
                    kind=EntityKind.THREAT,
                    position_m=(x, y, float(hm.elevation_at(x, y)) + t.height_m),
                )
            )
        return tuple(out)

    def order_counts(self) -> dict[str, Any]:
        """The planner's orders of the episode and its refusals (by op)."""
        return {
            "orders": self.orders_given,
            "refused": sum(self.refusals_by_op.values()),
            "refused_by_op": dict(sorted(self.refusals_by_op.items())),
        }

    # -------------------------------------------------------------------- helpers
    def _tanks(self) -> float:
        return math.fsum(self.logistics.fuel_pct(u.id) for u in self.units)

    def _near(self, a: Any, b: Any) -> bool:
        return math.dist(a.position_m[:2], b.position_m[:2]) <= self.config.radius_m

    def _route(
        self, start: Any, goal: Any, kind: str, arrive_m: float | None = None
    ) -> PurePursuit | None:
        """A route from ``start`` to ``goal`` on the ``kind`` costs, done within ``arrive_m``
        (default: the transfer range), or None when there is none."""
        pts = self.routes.plan(start, goal, kind)
        return None if pts is None else self._pursuit(pts, arrive_m)

    def _open(self, depot: str, tick: int) -> bool:
        """Whether ``depot`` is open at ``tick`` (local time from the environment's)."""
        span = self._hours[depot]
        if span is None:
            return True
        hour = (self.time_of_day_h + tick * self.dt_s / 3600.0) % 24.0
        a, b = span
        return a <= hour < b if a <= b else (hour >= a or hour < b)


def _xy(p: Any) -> tuple[float, float]:
    return float(p[0]), float(p[1])


def exposure_grid(
    hm: Any, threats_xy: list[tuple[float, float]], sensors: list[SensorParams]
) -> np.ndarray:
    """``(rows, cols)`` bool: the cells some threat sees (line of sight within its range)."""
    rows, cols = hm.shape
    seen = np.zeros((rows, cols), bool)
    for (tx, ty), sensor in zip(threats_xy, sensors, strict=True):
        reach = sensor.max_range_m
        top, left = hm.xy_to_rc(tx - reach, ty + reach)  # row 0 is north
        bottom, right = hm.xy_to_rc(tx + reach, ty - reach)
        r0, r1 = max(math.floor(top), 0), min(math.ceil(bottom) + 1, rows)
        c0, c1 = max(math.floor(left), 0), min(math.ceil(right) + 1, cols)
        if r0 >= r1 or c0 >= c1:
            continue
        rr, cc = (a.ravel() for a in np.mgrid[r0:r1, c0:c1])
        x, y = hm.rc_to_xy(rr, cc)
        near = np.hypot(x - tx, y - ty) <= reach
        if not near.any():
            continue
        targets = np.column_stack([x[near], y[near]])
        vis = visible_entities(hm, np.asarray((tx, ty), np.float64), targets, sensor)
        seen[rr[near][vis], cc[near][vis]] = True
    return seen


def place_threat(t: Any, j: int, sc: Any) -> tuple[float, float]:
    """Where threat ``t`` (the ``j``-th) stands: its xy, or a traversable cell drawn from its
    own stream at least its radius from the start.

    Raises:
        ConfigError: an xy off the map, or no cell to draw.
    """
    if t.xy != "sampled":
        return float(t.xy[0]), float(t.xy[1])
    from mjtestbed.enums import TerrainClass

    rng = np.random.default_rng(
        np.random.SeedSequence(sc.streams.seed, spawn_key=(THREAT_PLACE_STREAM, j))
    )
    cells = np.argwhere(sc.analysis.classes != TerrainClass.NO_GO)
    if not len(cells):
        raise ConfigError(f"resupply.threats[{j}] (id {t.id!r}): xy='sampled': no traversable cell")
    for _ in range(64):
        x, y = (float(v) for v in sc.heightmap.rc_to_xy(*cells[int(rng.integers(len(cells)))]))
        if math.dist((x, y), sc.start_xy) >= t.radius_m:
            return x, y
    raise ConfigError(
        f"resupply.threats[{j}] (id {t.id!r}): xy='sampled' found no traversable cell "
        f"{t.radius_m:g} m or more from the start"
    )


def place_depot(d: Any, j: int, sc: Any, spacing_m: float) -> tuple[float, float]:
    """Where depot ``d`` (the ``j``-th) stands on this world's terrain.

    Raises:
        ConfigError: an (x, y) off the map or on NO_GO, or no corridor cell to draw.
    """
    who = f"resupply.depots[{j}] (id {d.id!r})"
    if d.xy != "sampled":
        check_ground(sc, d.xy, f"{who}: xy={tuple(d.xy)}")
        return float(d.xy[0]), float(d.xy[1])
    from mjtestbed.enums import TerrainClass
    from mjtestbed.terrain.sampling import TerrainSampler

    rng = np.random.default_rng(
        np.random.SeedSequence(sc.streams.seed, spawn_key=(DEPOT_STREAM, j))
    )
    sampler = TerrainSampler(sc.heightmap, sc.analysis, clearance_m=3.0)
    labels = sampler.component_labels
    start_label = labels[cell_of(sc.heightmap, sc.start_xy)]
    for _ in range(64):
        p = sampler.sample(1, classes=(TerrainClass.MOBILITY_CORRIDOR,), rng=rng)
        x, y = float(p.x_m[0]), float(p.y_m[0])
        same = labels[cell_of(sc.heightmap, (x, y))] == start_label
        if same and math.dist((x, y), sc.start_xy) >= 3.0 * spacing_m:
            return x, y
    raise ConfigError(f"{who}: xy='sampled' found no corridor cell in the start's component")
