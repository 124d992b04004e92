"""Resupply as physics (``resupply.model = "rendezvous"``): tankers, depots, transfers, threats.

One :class:`Rendezvous` per kernel world. Each tick the kernel asks it for the tankers'
commands and which units stand still for a transfer (stage 2), and after the burn (stage 5) it
runs the services (stage 6):

- a **request** of a unit goes to the logistics planner (``nearest``: the nearest tanker that
  is at home or on its way back, with cargo, straight-line distance), which plans the tanker's
  route on the classes to where the unit stands and dispatches it at once; the unit holds
  (RESUPPLYING) until it is served. No tanker free with cargo: a DENIAL, with the cooldown;
- a **transfer** runs while the tanker and its customer stand within ``radius_m`` of each other,
  both slower than 0.2 m/s, at ``transfer_pct_per_s``, until the customer's tank is at
  ``logistics.refill_fuel_pct`` or the cargo is out. It is a SUCCESS when it began within
  ``on_time_s`` of the request, else a LATENCY; the tanker then drives home;
- a tanker runs on its cargo (what it burns is pumped from its cargo into its tank each
  tick); at home (within ``radius_m`` of its depot, stopped, the depot open) it loads cargo
  from the depot's stock;
- the ``covered`` planner instead plans the tanker's route on costs that charge
  ``exposure_weight`` extra per metre of ground a known threat sees, meets a unit that stands
  on seen ground at the first covered point ahead of it toward its goal within
  ``rv_search_m`` (the unit drives there and waits), and keeps ``reserve_pct`` of cargo for
  the tanker's own drive (it is dispatched only with more, and stops pumping at it);
- a **threat** (``targets = "all"``; ``"supply"``: tankers only) that sees a vehicle (line of
  sight within its radius, :mod:`mjtestbed.sensing`)
  interdicts it with probability ``1 - exp(-hazard_per_s * dt)`` per tick of exposure, drawn
  from the world's own threat stream; an interdicted vehicle stops for good (IMMOBILIZED, its
  reason says by what), a tanker's cargo is lost, and a customer whose tanker was lost gets a
  DENIAL.

Fuel moves only between tanks and stores (:mod:`mjtestbed.logistics.stores`), so the episode's
:meth:`Rendezvous.balance` closes: start = end + burnt + lost.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from mjtestbed.enums import EpisodeOutcome, OperationalStatus, ServiceOutcome
from mjtestbed.errors import ConfigError
from mjtestbed.fleet.resupply import ResupplyConfig
from mjtestbed.fleet.units import Unit, cell_of, check_ground
from mjtestbed.logistics.manager import LogisticsEvent, LogisticsManager
from mjtestbed.logistics.stores import FuelStores, Store, fuel_balance
from mjtestbed.sensing import SensorParams, visible_entities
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
"""A unit walked to its rendezvous point (``covered``) is there within this distance, m."""
IDLE, OUTBOUND, TRANSFER, HOMEBOUND = "idle", "outbound", "transfer", "homebound"


@dataclass
class Tanker:
    """A tanker's job: its home, its state and the customer it serves."""

    unit: Unit
    home: str
    state: str = IDLE
    customer: Unit | None = None
    route: PurePursuit | None = None
    requested: int = 0
    started: int | None = None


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
    ) -> None:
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
            self.tankers.append(Tanker(u, u.home))
        self._costs = geometric_costs(
            scenario.analysis.classes, scenario.heightmap.cell_size_m, clearance_m=1.5
        )
        self._fallback = geometric_costs(scenario.analysis.classes)
        self._rng = np.random.default_rng(
            np.random.SeedSequence(scenario.streams.seed, spawn_key=(THREAT_STREAM,))
        )
        self._sensors = [
            SensorParams(
                sensor_height_m=t.height_m,
                target_height_m=config.target_height_m,
                max_range_m=t.radius_m,
            )
            for t in config.threats
        ]
        self.threat_xy = [place_threat(t, j, scenario) for j, t in enumerate(config.threats)]
        self.covered = config.planner == "covered"
        self.exposed: np.ndarray | None = None  # cells a known threat sees (covered only)
        if self.covered and config.threats:
            self.exposed = exposure_grid(scenario.heightmap, self.threat_xy, self._sensors)
            penalty = 1.0 + config.exposure_weight
            self._costs = np.where(self.exposed, self._costs * penalty, self._costs)
        # a customer's walk to its rendezvous point (covered): its route and end point
        self._rv: dict[str, tuple[PurePursuit, tuple[float, float]]] = {}
        self.waits_s: list[float] = []  # each served request: request to transfer start, s
        self._waiting: dict[str, Tanker | None] = {}  # customer id -> its tanker
        self.start_total_pct = self._tanks() + self.stores.total()

    # -------------------------------------------------------------------- commands (stage 2)
    def holds(self, u: Unit) -> bool:
        """Whether the planner drives ``u`` this tick (:meth:`customer_command`) instead of its
        SUT: a customer waits for its tanker (``covered`` first walks it to its rendezvous
        point)."""
        return u.id in self._waiting

    def customer_command(self, u: Unit, states: Any) -> tuple[float, float]:
        """The drive of a unit that waits for its tanker: to its rendezvous point (``covered``,
        on seen ground), else a stop where it stands."""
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
        if t.state in (OUTBOUND, HOMEBOUND) and t.route is not None:
            if t.state == OUTBOUND and self._near(st, states[t.customer.id]):  # type: ignore[union-attr]
                t.state, t.started = TRANSFER, None
                return (0.0, 0.0)
            if (
                t.state == HOMEBOUND
                and math.dist((x, y), self.depot_xy[t.home]) <= self.config.radius_m
            ):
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
        """A unit asks for fuel: dispatch the nearest free tanker, or deny at once."""
        why = self.logistics.rejection(u.id, tick)
        if why is not None:
            return self.logistics.reject(u.id, tick, why)
        st = states[u.id]
        here = (st.position_m[0], st.position_m[1])
        reserve = self.config.reserve_pct if self.covered else 0.0
        free = [
            t
            for t in self.tankers
            if t.state in (IDLE, HOMEBOUND)
            and t.unit.outcome is None
            and self.stores.amount(t.unit.id) > reserve
            and self.logistics.status(t.unit.id) is not OperationalStatus.DISABLED
        ]
        free.sort(key=lambda t: math.dist(here, states[t.unit.id].position_m[:2]))
        meet, walk = self._meeting_point(here, u.goal_xy)
        for t in free:
            route = self._route(states[t.unit.id].position_m[:2], meet)
            if route is None:
                continue
            t.state, t.customer, t.route, t.requested = OUTBOUND, u, route, tick
            self._waiting[u.id] = t
            if walk is not None:
                self._rv[u.id] = (walk, meet)
            self.logistics.hold(u.id, tick, f"waiting on tanker {t.unit.id}")
            return None
        return self.logistics.note_service(
            u.id,
            tick,
            ServiceOutcome.DENIAL,
            "no tanker free with cargo and a route to it",
            cooldown_ticks=self.cooldown_ticks,
        )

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
        reserve = self.config.reserve_pct if self.covered else 0.0
        want = self.refill_pct - self.logistics.fuel_pct(c.id)
        if reserve:
            want = min(want, max(0.0, self.stores.amount(t.unit.id) - reserve))
        taken = self.stores.draw(t.unit.id, want, self.dt_s, self.config.transfer_pct_per_s)
        put = self.logistics.add_fuel(c.id, taken, tick, f"from tanker {t.unit.id}")
        if put < taken:
            self.stores.put_back(t.unit.id, taken - put)
        full = self.logistics.fuel_pct(c.id) >= self.refill_pct - 1e-9
        if not (full or self.stores.amount(t.unit.id) <= reserve):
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
        t.customer = None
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
            t.route = self._route(states[t.unit.id].position_m[:2], self.depot_xy[t.home])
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
        if t.state != IDLE or u.outcome is not None or not self._open(t.home, tick):
            return
        st = states[u.id]
        if math.dist(st.position_m[:2], self.depot_xy[t.home]) > self.config.radius_m:
            return
        if st.speed_mps >= STOPPED_MPS:
            return
        self.stores.move(t.home, u.id, self.stores.stores[u.id].room(), self.dt_s)

    def _threats(self, tick: int, states: Any) -> list[LogisticsEvent]:
        if not self.config.threats:
            return []
        alive = [u for u in self.units if u.outcome is None]
        if not alive:
            return []
        xyz = np.array([states[u.id].position_m for u in alive], np.float64)
        hm = self.scenario.heightmap
        for threat, where, sensor in zip(
            self.config.threats, self.threat_xy, self._sensors, strict=True
        ):
            seen = visible_entities(hm, np.asarray(where, np.float64), xyz, sensor)
            p = 1.0 - math.exp(-threat.hazard_per_s * self.dt_s)
            for u, exposed in zip(alive, seen.tolist(), strict=True):
                if not exposed or u.outcome is not None:
                    continue
                if threat.targets == "supply" and u.role != "tanker":
                    continue
                if self._rng.random() < p:
                    u.end(
                        EpisodeOutcome.IMMOBILIZED,
                        f"interdicted by threat {threat.id} at tick {tick}",
                        tick,
                    )
                    u.interdicted = True
                    if u.role == "tanker":
                        self.stores.lose(u.id)
        return []

    # -------------------------------------------------------------------- results
    def balance(self, burnt_pct: float) -> dict[str, float]:
        """The episode's fuel ledger (:func:`~mjtestbed.logistics.stores.fuel_balance`)."""
        return fuel_balance(self.start_total_pct, burnt_pct, self.stores, self._tanks())

    def depot_stocks(self) -> dict[str, float]:
        """Each depot's stock now, %."""
        return {d: self.stores.amount(d) for d in self.depot_xy}

    # -------------------------------------------------------------------- helpers
    def _tanks(self) -> float:
        return math.fsum(self.logistics.fuel_pct(u.id) for u in self.units)

    def _meeting_point(
        self, here: tuple[float, float], goal: tuple[float, float] | None
    ) -> tuple[tuple[float, float], PurePursuit | None]:
        """Where a tanker meets a unit at ``here``, and the unit's route there (None: it waits
        where it stands). ``covered`` meets a unit that stands on seen ground at the first
        reachable point ahead of it toward its ``goal``, within ``rv_search_m`` (the way it
        goes anyway), that no threat sees within half the transfer range; when there is none
        it meets it where it is."""
        if self.exposed is None or goal is None:
            return here, None
        hm = self.scenario.heightmap
        if not self.exposed[cell_of(hm, here)]:
            return here, None
        span = min(self.config.rv_search_m, math.dist(here, goal))
        step = min(hm.cell_size_m)
        for k in range(1, int(span / step) + 1):
            f = k * step / math.dist(here, goal)
            point = (here[0] + f * (goal[0] - here[0]), here[1] + f * (goal[1] - here[1]))
            rc = cell_of(hm, point)
            if not math.isfinite(self._costs[rc]) or self._seen_near(
                rc, 0.5 * self.config.radius_m
            ):
                continue
            walk = self._route(here, point, arrive_m=WALK_ARRIVE_M)
            if walk is not None:
                return point, walk
        return here, None

    def _seen_near(self, rc: tuple[int, int], margin_m: float) -> bool:
        """Whether a threat sees any cell within ``margin_m`` of cell ``rc`` (covered only):
        a tanker that stops to pump within its range of a point stands there."""
        assert self.exposed is not None
        dx, dy = self.scenario.heightmap.cell_size_m
        kr, kc = int(margin_m / dy), int(margin_m / dx)
        r, c = rc
        rows, cols = self.exposed.shape
        r0, c0 = max(r - kr, 0), max(c - kc, 0)
        window = self.exposed[r0 : min(r + kr + 1, rows), c0 : min(c + kc + 1, cols)]
        rr, cc = np.nonzero(window)
        return bool(np.any(np.hypot((rr + r0 - r) * dy, (cc + c0 - c) * dx) <= margin_m))

    def _near(self, a: Any, b: Any) -> bool:
        return math.dist(a.position_m[:2], b.position_m[:2]) <= self.config.radius_m

    def _route(self, start: Any, goal: Any, arrive_m: float | None = None) -> PurePursuit | None:
        """A route from ``start`` to ``goal`` on the planner's costs, done within ``arrive_m``
        (default: the transfer range), or None when there is none."""
        try:
            pts = plan_route(
                self.scenario.heightmap,
                self._costs,
                (float(start[0]), float(start[1])),
                (float(goal[0]), float(goal[1])),
                fallback_costs=self._fallback,
            )
        except PlanningError:
            return None
        arrive = self.config.radius_m if arrive_m is None else arrive_m
        return PurePursuit(pts, self.max_speed, self.max_yaw, goal_radius_m=arrive)

    def _open(self, depot: str, tick: int) -> bool:
        """Whether ``depot`` is open at ``tick`` (local time from the environment's)."""
        span = self._hours[depot]
        if span is None:
            return True
        hour = (self.time_of_day_h + tick * self.dt_s / 3600.0) % 24.0
        a, b = span
        return a <= hour < b if a <= b else (hour >= a or hour < b)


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
