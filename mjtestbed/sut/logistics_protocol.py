"""What a logistics planner sees and what it may order (``resupply.model = "rendezvous"``).

Every tick, the logistics planner (the built-in ``nearest`` or ``covered``, or an external SUT
over lockstep protocol 2 with ``resupply.planner = "external"``) gets one
:class:`LogisticsView`: the requests that wait for its answer, every tanker's state, the depots'
stocks, the threats it knows, and the refusals of its last orders. It answers with a list of
orders (:data:`Order`): dispatch a tanker to a request (its rendezvous point, its route), deny a
request, send a tanker along waypoints, hold it, or send it to load at a depot.

The kernel carries the orders out in the order given. An order that breaks a rule (an unknown
tanker, a rendezvous point on NO_GO ground, a restock from an empty depot, a malformed order)
is refused: the refusal, with its reason, is in the next view's ``refusals`` and counted in the
summary's ``logistics_refusals``, and the episode goes on.
"""

from __future__ import annotations

import json
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StrictBool,
    StrictFloat,
    StrictInt,
    StrictStr,
    TypeAdapter,
    ValidationError,
)

from mjtestbed.errors import format_validation_error

_CONFIG = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)

Vec2 = tuple[StrictFloat, StrictFloat]
Id = Annotated[StrictStr, Field(min_length=1, max_length=64)]

TankerState = Literal["idle", "outbound", "transfer", "homebound", "moving", "held"]
"""idle: at rest (loads when at its depot); outbound: to its customer; transfer: pumping;
homebound: to its depot; moving: along a planner's route; held: stopped by the planner."""


class _Model(BaseModel):
    model_config = _CONFIG


# --------------------------------------------------------------------------- the view


class RequestView(_Model):
    """A unit's request for fuel that waits for the planner's answer."""

    customer: Id = Field(description="The unit that asked.")
    tick: StrictInt = Field(ge=0, description="The tick it asked at.")
    position_xy: Vec2 = Field(description="Where it stands now (x, y), m.")
    goal_xy: Vec2 = Field(description="Its goal (x, y), m.")
    fuel_pct: StrictFloat = Field(description="Its fuel now, %.")
    refused_tankers: tuple[Id, ...] = Field(
        (), description="Tankers whose dispatch to this request was refused (no route)."
    )


class TankerView(_Model):
    """A tanker's state (its pose is in the manifest too)."""

    id: Id = Field(description="Its unit id.")
    state: TankerState = Field(description="What it is doing.")
    customer: Id | None = Field(description="The unit it serves, if any.")
    position_xy: Vec2 = Field(description="Where it stands (x, y), m.")
    cargo_pct: StrictFloat = Field(description="Fuel it carries for others, % of a tank.")
    fuel_pct: StrictFloat = Field(description="Its own tank, %.")
    home: Id = Field(description="Its home depot.")
    base: Id = Field(description="The depot it loads at and returns to (home, or a restock's).")
    lost: StrictBool = Field(description="It has its outcome (interdicted, stuck, starved).")
    disabled: StrictBool = Field(description="Its own tank ran dry.")


class DepotView(_Model):
    """A depot and its stock."""

    id: Id = Field(description="Depot id.")
    xy: Vec2 = Field(description="Its position (x, y), m.")
    stock_pct: StrictFloat = Field(description="Fuel in stock, % of a tank.")
    open: StrictBool = Field(description="Open now (its opening hours).")


class ThreatView(_Model):
    """A threat the planner knows (every configured threat: the intelligence picture)."""

    id: Id = Field(description="Threat id.")
    xy: Vec2 = Field(description="Its position (x, y), m.")
    radius_m: StrictFloat = Field(description="Its reach, m.")
    hazard_per_s: StrictFloat = Field(description="Interdiction rate per second of exposure.")
    targets: Literal["all", "supply"] = Field(description="What it interdicts.")


class Refusal(_Model):
    """An order the kernel did not carry out, and why."""

    tick: StrictInt = Field(ge=0, description="The tick of the orders it was in.")
    index: StrictInt = Field(ge=0, description="Its place in those orders (0 first).")
    op: StrictStr = Field(description="Its op (as given; '' when there was none).")
    reason: StrictStr = Field(description="Why, naming the field and the rule.")


class LogisticsView(_Model):
    """What the logistics planner is told each tick (``fleet_observation.logistics``)."""

    requests: tuple[RequestView, ...] = Field(description="Requests waiting, oldest first.")
    tankers: tuple[TankerView, ...] = Field(description="Every tanker, in fleet order.")
    depots: tuple[DepotView, ...] = Field(description="Every depot, in config order.")
    threats: tuple[ThreatView, ...] = Field(
        description="The threats the planner knows (with partial observability: those seen "
        "by a vehicle of the fleet or that have fired)."
    )
    refusals: tuple[Refusal, ...] = Field(description="Refusals of the last tick's orders.")


class LogisticsStart(_Model):
    """The logistics part of a ``fleet_episode_start`` (``resupply.planner = "external"``)."""

    radius_m: StrictFloat = Field(description="Transfer range between two vehicles, m.")
    transfer_pct_per_s: StrictFloat = Field(description="Pump rate into a vehicle, %/s.")
    on_time_s: StrictFloat = Field(description="A transfer started within this is a SUCCESS, s.")
    refill_pct: StrictFloat = Field(description="A customer is filled up to this, %.")
    exposure_weight: StrictFloat = Field(
        description='Extra cost per metre of seen ground of route = "covered".'
    )
    view: LogisticsView = Field(description="The view at tick 0.")


# --------------------------------------------------------------------------- the orders


class Dispatch(_Model):
    """Send a tanker to a request: it drives to the rendezvous point and pumps there."""

    op: Literal["dispatch"]
    tanker: Id = Field(description="The tanker (idle, homebound, moving or held; with cargo).")
    customer: Id = Field(description="The unit whose request it answers.")
    rendezvous_xy: Vec2 | None = Field(
        None,
        description="Where they meet (x, y), m; None: where the customer stands. Elsewhere, "
        "the customer drives there and waits.",
    )
    waypoints: tuple[Vec2, ...] | None = Field(
        None,
        description="The tanker's route to the rendezvous point, through these points; None: "
        "the kernel plans it on the classes (route).",
    )
    route: Literal["shortest", "covered"] = Field(
        "shortest",
        description="How the kernel plans what is not given: shortest, or covered (charges "
        "exposure_weight extra per metre of ground a known threat sees).",
    )
    keep_pct: StrictFloat = Field(
        0.0,
        ge=0.0,
        description="Cargo the tanker keeps for its own drive (it stops pumping at it).",
    )


class Deny(_Model):
    """Refuse a request: the customer gets a DENIAL (and the denial cooldown)."""

    op: Literal["deny"]
    customer: Id = Field(description="The unit whose request is refused.")
    reason: StrictStr = Field("denied by the logistics planner", description="Why, in words.")


class Route(_Model):
    """Send a tanker along waypoints: to its customer (outbound), or to the last point."""

    op: Literal["route"]
    tanker: Id = Field(description="The tanker (not while it pumps).")
    waypoints: tuple[Vec2, ...] = Field(min_length=1, description="The points, in order.")


class Hold(_Model):
    """Stop a tanker where it is until another order (a held outbound tanker keeps its
    customer waiting)."""

    op: Literal["hold"]
    tanker: Id = Field(description="The tanker.")


class Restock(_Model):
    """Send a tanker to load at a depot (which becomes the one it returns to)."""

    op: Literal["restock"]
    tanker: Id = Field(description="The tanker (without a customer).")
    depot: Id | None = Field(None, description="The depot; None: its home.")


Order = Annotated[Dispatch | Deny | Route | Hold | Restock, Field(discriminator="op")]
"""One logistics order (``fleet_command.orders`` items)."""

LogisticsOrder = TypeAdapter(Order)
"""Validates one order (JSON Schema: ``bridge/schemas/LockstepLogisticsOrder.schema.json``)."""


def parse_order(
    tick: int, index: int, data: Any
) -> Dispatch | Deny | Route | Hold | Restock | Refusal:
    """The order ``data`` (a JSON object), or the :class:`Refusal` that names what is wrong."""
    try:  # as JSON (strict: arrays are the tuples, no strings for numbers)
        return LogisticsOrder.validate_json(json.dumps(data, allow_nan=False))
    except (ValidationError, ValueError) as exc:
        if not isinstance(exc, ValidationError):  # NaN or infinity: JSON has none
            return Refusal(tick=tick, index=index, op="", reason=f"not JSON: {exc}")
        op = data.get("op") if isinstance(data, dict) else None
        return Refusal(
            tick=tick,
            index=index,
            op=op if isinstance(op, str) else "",
            reason=format_validation_error(exc),
        )
