"""The built-in logistics planners (``resupply.planner``): they read a
:class:`~mjtestbed.sut.logistics_protocol.LogisticsView` and give orders, as an external one does.

- ``nearest``: each waiting request, oldest first, gets the nearest tanker that is free (idle,
  homebound, moving or held, not lost, with cargo, not refused for it before), by straight-line
  distance from where it stands (ties: fleet order), dispatched at once on the shortest route
  to where the unit stands; with no such tanker, a DENIAL;
- ``covered``: the same choice among tankers with more than ``reserve_pct`` of cargo (which they
  keep for their own drive), routes that charge ``exposure_weight`` extra per metre of ground a
  known threat sees, and, for a unit that stands on seen ground, a rendezvous point on covered
  ground ahead of it toward its goal within ``rv_search_m`` (it drives there and waits).

``bridge/clients/python/sut_client.py --logistics nearest`` and the C++ client compute
``nearest`` from the view on the wire; they give the same episodes, byte for byte.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mjtestbed.fleet.units import cell_of
from mjtestbed.sut.logistics_protocol import Deny, Dispatch, LogisticsView, RequestView, TankerView

FREE_STATES = ("idle", "homebound", "moving", "held")
"""The states of a tanker that may be dispatched (it has no customer)."""
NO_TANKER = "no tanker free with cargo and a route to it"


def free_tankers(
    view: LogisticsView, req: RequestView, keep_pct: float, taken: set[str]
) -> list[TankerView]:
    """The tankers that may serve ``req``, nearest first (squared distance; ties in fleet
    order): free, not lost or disabled, with more than ``keep_pct`` of cargo, not ``taken`` by
    an earlier request of the same view and not refused for this request before."""
    rx, ry = req.position_xy
    free = [
        t
        for t in view.tankers
        if t.state in FREE_STATES
        and not t.lost
        and not t.disabled
        and t.cargo_pct > keep_pct
        and t.id not in taken
        and t.id not in req.refused_tankers
    ]
    return sorted(free, key=lambda t: _d2(t.position_xy, (rx, ry)))


def _d2(a: tuple[float, float], b: tuple[float, float]) -> float:
    dx, dy = a[0] - b[0], a[1] - b[1]
    return dx * dx + dy * dy  # products, not ** 2: any language rounds them alike


class Nearest:
    """The nearest free tanker, at once, on the shortest route, to where the unit stands."""

    name = "nearest"
    keep_pct = 0.0  # the cargo a dispatched tanker keeps

    def orders(self, view: LogisticsView) -> list[Any]:
        """One dispatch or denial per waiting request, oldest first."""
        out: list[Any] = []
        taken: set[str] = set()
        for req in view.requests:
            free = free_tankers(view, req, self.keep_pct, taken)
            if free:
                taken.add(free[0].id)
                out.append(self.dispatch(req, free[0].id))
            else:
                out.append(Deny(op="deny", customer=req.customer, reason=NO_TANKER))
        return out

    def dispatch(self, req: RequestView, tanker: str) -> Dispatch:
        """The dispatch of ``tanker`` to ``req``: to where the unit stands, the shortest way."""
        return Dispatch(op="dispatch", tanker=tanker, customer=req.customer)


class Covered(Nearest):
    """Covered routes, a cargo reserve and rendezvous points on covered ground: the choice of
    :class:`Nearest` among tankers with more than the reserve.

    Args:
        config: the ``[resupply]`` section (``reserve_pct``, ``rv_search_m``, ``radius_m``).
        routes: the world's :class:`~mjtestbed.fleet.rendezvous.RoutePlanner`.
    """

    name = "covered"

    def __init__(self, config: Any, routes: Any) -> None:
        self.config, self.routes = config, routes
        self.keep_pct = float(config.reserve_pct)

    def dispatch(self, req: RequestView, tanker: str) -> Dispatch:
        """The dispatch of ``tanker`` to ``req`` on covered routes, keeping the reserve, to a
        meeting point on covered ground when the unit stands in sight."""
        return Dispatch(
            op="dispatch",
            tanker=tanker,
            customer=req.customer,
            rendezvous_xy=self.meeting_point(req.position_xy, req.goal_xy),
            route="covered",
            keep_pct=self.keep_pct,
        )

    def meeting_point(
        self, here: tuple[float, float], goal: tuple[float, float]
    ) -> tuple[float, float] | None:
        """Where to meet a unit at ``here``: None (where it stands) unless a known threat sees
        it there; then the first point ahead of it toward its ``goal``, within
        ``rv_search_m``, that no threat sees within half the transfer range and that it can
        drive to (None when there is none)."""
        exposed, hm = self.routes.exposed, self.routes.heightmap
        if exposed is None or not exposed[cell_of(hm, here)]:
            return None
        costs = self.routes.costs("covered")
        span = min(self.config.rv_search_m, math.dist(here, goal))
        step = min(hm.cell_size_m)
        for k in range(1, int(span / step) + 1):
            f = k * step / math.dist(here, goal)
            point = (here[0] + f * (goal[0] - here[0]), here[1] + f * (goal[1] - here[1]))
            rc = cell_of(hm, point)
            if not math.isfinite(costs[rc]) or self._seen_near(rc, 0.5 * self.config.radius_m):
                continue
            if self.routes.plan(here, point, "covered") is not None:
                return point
        return None

    def _seen_near(self, rc: tuple[int, int], margin_m: float) -> bool:
        """Whether a threat sees any cell within ``margin_m`` of cell ``rc``: a tanker that
        stops to pump within its range of a point stands there."""
        exposed = self.routes.exposed
        dx, dy = self.routes.heightmap.cell_size_m
        kr, kc = int(margin_m / dy), int(margin_m / dx)
        r, c = rc
        rows, cols = exposed.shape
        r0, c0 = max(r - kr, 0), max(c - kc, 0)
        window = exposed[r0 : min(r + kr + 1, rows), c0 : min(c + kc + 1, cols)]
        rr, cc = np.nonzero(window)
        return bool(np.any(np.hypot((rr + r0 - r) * dy, (cc + c0 - c) * dx) <= margin_m))


def make_logistics_planner(config: Any, routes: Any) -> Nearest | Covered | None:
    """The built-in planner of ``config.planner``, or None for ``external`` (a lockstep SUT)."""
    if config.planner == "nearest":
        return Nearest()
    if config.planner == "covered":
        return Covered(config, routes)
    return None
