"""Built-in SUTs: the paper's greedy baseline, greedy that replans when weather changes the
classes, a risk-aware planner and a naive direct driver."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from mjtestbed.enums import OperationalStatus
from mjtestbed.errors import ConfigError
from mjtestbed.sut.planning import (
    PlanningError,
    PurePursuit,
    geometric_costs,
    plan_route,
    slope_aware_costs,
    straight_route,
)
from mjtestbed.sut.protocol import (
    STOP,
    Command,
    MissionContext,
    Reclassification,
    Telemetry,
    own_entity,
    yaw_from_quat_wxyz,
)

_MISSING = object()


def entity_fuel_status(manifest: Any, entity_id: str) -> tuple[float, OperationalStatus]:
    """``(fuel_pct, status)`` of ``entity_id`` in a manifest; ``(100, NOMINAL)`` before tick 0."""
    ent = own_entity(manifest, entity_id)
    if ent is None:
        return 100.0, OperationalStatus.NOMINAL
    fuel = getattr(ent, "fuel_pct", _MISSING)
    if fuel is _MISSING:
        fuel = getattr(ent, "fuel", 100.0)
    status = getattr(ent, "status", OperationalStatus.NOMINAL)
    return float(fuel), status if type(status) is OperationalStatus else OperationalStatus(status)


class _RouteFollower:
    """Shared machinery: a planned route, pure pursuit, and a resupply policy."""

    name = "base"
    halt_while_waiting_pct: float | None = None
    replans = True  # on a reclassification (False: the route does not read the classes)

    def __init__(self) -> None:
        self.context: MissionContext | None = None
        self.route = None
        self._follower: PurePursuit | None = None
        self._xy: tuple[float, float] | None = None  # where the last observation had it
        self.reclassifications = 0

    def plan(self, context: MissionContext):  # pragma: no cover - overridden
        raise NotImplementedError

    def reset(self, context: MissionContext) -> None:
        self.context = context
        self._xy = None
        self.reclassifications = 0
        self._follow(self.plan(context))

    def _follow(self, route) -> None:
        ctx = self.context
        assert ctx is not None
        self.route = route
        self._follower = PurePursuit(
            route, ctx.max_speed_mps, ctx.max_yaw_rate_rps, goal_radius_m=ctx.goal_radius_m
        )

    def reclassify(self, event: Reclassification) -> None:
        """Weather changed the classes: plan again on them from where the vehicle is (the old
        route stays when the new classes leave no route)."""
        if self.context is None:
            return
        self.reclassifications += 1
        self.context = replace(self.context, classes=event.classes)
        if not self.replans:
            return
        try:
            route = self.plan(replace(self.context, start_xy=self._xy or self.context.start_xy))
        except PlanningError:
            return
        self._follow(route)

    def observe(self, manifest: Any, telemetry: Telemetry) -> Command:
        if self.context is None or self._follower is None:
            return STOP
        ctx = self.context
        fuel, status = entity_fuel_status(manifest, ctx.entity_id)
        if status is OperationalStatus.DISABLED:
            return STOP
        x, y = float(telemetry.position_m[0]), float(telemetry.position_m[1])
        self._xy = (x, y)
        speed, yaw_rate = self._follower.command(x, y, yaw_from_quat_wxyz(telemetry.quat_wxyz))
        waiting = status is OperationalStatus.RESUPPLYING
        request = fuel < ctx.request_pct and not waiting
        if (
            waiting
            and self.halt_while_waiting_pct is not None
            and fuel < self.halt_while_waiting_pct
        ):
            speed, yaw_rate = 0.0, 0.0  # station-keep: spend nothing but idle burn on the wait
        return Command(forward_mps=speed, yaw_rate_rps=yaw_rate, request_resupply=request)


class GreedySut(_RouteFollower):
    """The paper's baseline: geometric shortest path, resupply only when nearly empty.

    The route is the shortest path over traversable cells (NO_GO is a wall to it, not a cost);
    slope does not enter the plan. It asks for resupply below ``context.request_pct`` (10 % by
    default) and keeps driving while it waits. Its only concession to the terrain is a
    half-vehicle clearance from NO_GO, so it does not plan through gaps narrower than the hull.
    It plans once: when weather reclassifies the map it keeps its route (:class:`ReplanningSut`
    plans again).
    """

    name = "greedy"
    clearance_m = 1.5  # half the vehicle's width: the plan may not squeeze between NO_GO cells
    replans = False

    def plan(self, context: MissionContext):
        hm = context.heightmap
        return plan_route(
            hm,
            geometric_costs(context.classes, hm.cell_size_m, clearance_m=self.clearance_m),
            context.start_xy,
            context.goal_xy,
            fallback_costs=geometric_costs(context.classes),
        )


class ReplanningSut(GreedySut):
    """Greedy that plans again, from where the vehicle is, whenever weather reclassifies the
    map (the baseline against which greedy's one plan is judged in a storm)."""

    name = "replanning"
    replans = True


class RiskAwareSut(_RouteFollower):
    """Slope-aware least-cost route around NO_GO with a clearance, and a 30 % fuel reserve.

    Cost per metre is the fuel factor ``1 + θ/30`` with a soft margin near NO_GO; cells within
    the vehicle clearance of NO_GO are impassable (dropped if that disconnects the goal). It asks
    for resupply below ``context.request_pct`` (30 % by default) and, while waiting with less
    than 15 % fuel, stops so that only the idle burn runs.
    """

    name = "risk_aware"
    halt_while_waiting_pct = 15.0

    def plan(self, context: MissionContext):
        hm = context.heightmap
        costs = slope_aware_costs(context.classes, context.slope_deg, hm.cell_size_m)
        fallback = slope_aware_costs(
            context.classes, context.slope_deg, hm.cell_size_m, clearance_m=0.0
        )
        return plan_route(hm, costs, context.start_xy, context.goal_xy, fallback_costs=fallback)


class DirectSut(_RouteFollower):
    """A naive driver: a straight line to the goal whatever the terrain (for stress tests)."""

    name = "direct"
    replans = False

    def plan(self, context: MissionContext):
        return straight_route(context.start_xy, context.goal_xy)


SUTS: dict[str, type[_RouteFollower]] = {
    "greedy": GreedySut,
    "replanning": ReplanningSut,
    "risk_aware": RiskAwareSut,
    "direct": DirectSut,
}


def make_sut(name: str) -> _RouteFollower:
    """A fresh built-in SUT by name.

    Raises:
        ConfigError: unknown name.
    """
    try:
        return SUTS[name]()
    except KeyError:
        raise ConfigError(f"sut={name!r} is unknown; choose one of {', '.join(SUTS)}") from None


def default_request_pct(name: str, greedy_pct: float, risk_aware_pct: float) -> float:
    """Resupply threshold of a built-in SUT from the episode config's two fields."""
    return risk_aware_pct if name == "risk_aware" else greedy_pct
