"""The ``[resupply]`` of an episode config: the paper's trial, or resupply as physics.

``model = "bernoulli"`` (the default) is the paper's eq. 6: a request is a categorical trial
at the moment it is made (success, denial, latency), as it always was. ``model =
"rendezvous"`` makes resupply a physical process on the fleet (:mod:`mjtestbed.kernel.
rendezvous`): depots hold stock, tankers (fleet units with ``role = "tanker"``) drive routes
planned on the classes to the unit that asked, burn fuel by the same model, and pump fuel
across while both stand within ``radius_m`` of each other; threats interdict what they see.
Success, delay and interdiction then come from routes and timing, not dice.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from mjtestbed.fleet.config import Point, first_duplicate

_FROZEN = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class DepotConfig(BaseModel):
    """A fuel depot: a stock at a place, a pump, opening hours."""

    model_config = _FROZEN

    id: str = Field(pattern=r"^[A-Za-z0-9_.-]{1,64}$", description="Depot id.")
    xy: Point | Literal["sampled"] = Field(
        description="Position (x, y), m; or sampled: a corridor cell of the start's component "
        "drawn from the depot's own stream, at least fleet.spacing_m x 3 from the start."
    )
    stock_pct: float = Field(1000.0, ge=0.0, description="Fuel in stock, % of a vehicle tank.")
    pump_pct_per_s: float = Field(
        20.0, gt=0.0, description="Pump rate into a tanker or a tank, % of a tank per second."
    )
    open_h: tuple[float, float] | None = Field(
        None, description="Opening hours (from, to) in the local time of day, h; None: always."
    )

    @model_validator(mode="after")
    def _hours(self) -> DepotConfig:
        if self.open_h is not None and not all(0.0 <= h <= 24.0 for h in self.open_h):
            raise ValueError(f"depot {self.id!r}: open_h={self.open_h} must be hours in [0, 24]")
        return self


class ThreatConfig(BaseModel):
    """A threat on the ground: what it sees within its radius, it may interdict."""

    model_config = _FROZEN

    id: str = Field(pattern=r"^[A-Za-z0-9_.-]{1,64}$", description="Threat id.")
    xy: Point | Literal["sampled"] = Field(
        description="Position (x, y), m; or sampled: a traversable cell drawn from the "
        "threat's own stream, at least its radius from the start."
    )
    radius_m: float = Field(gt=0.0, description="Reach: range of sight and fire, m.")
    hazard_per_s: float = Field(
        ge=0.0,
        description="Lethality: interdiction rate per second of exposure (a vehicle it sees is "
        "interdicted within dt with probability 1 - exp(-hazard * dt)).",
    )
    height_m: float = Field(3.0, ge=0.0, description="Its sensor height above the ground, m.")
    targets: Literal["all", "supply"] = Field(
        "all",
        description="What it interdicts: all (every vehicle it sees) or supply (tankers only: "
        "an ambush on the supply lines).",
    )


class ResupplyConfig(BaseModel):
    """How resupply works in an episode."""

    model_config = _FROZEN

    model: Literal["bernoulli", "rendezvous"] = Field(
        "bernoulli",
        description="bernoulli: the paper's trial at the request (eq. 6); rendezvous: tankers "
        "drive to the unit that asked.",
    )
    planner: Literal["nearest", "covered", "external"] = Field(
        "nearest",
        description="Logistics planner: nearest (the nearest tanker with cargo, at once, on "
        "the shortest route, to where the unit stands); covered (routes that avoid ground a "
        "known threat sees, a rendezvous point on covered ground ahead of the unit, and a "
        "cargo reserve the tanker keeps for its own drive); external (the lockstep SUT, "
        "protocol 2: it gets the logistics view each tick and gives the orders).",
    )
    reserve_pct: float = Field(
        30.0,
        ge=0.0,
        description="covered: cargo a tanker keeps for its own drive, % of a tank (it is "
        "dispatched only with more, and stops pumping at it).",
    )
    exposure_weight: float = Field(
        10.0,
        ge=0.0,
        description="covered: extra route cost per metre on ground a threat sees, in metres "
        "of unseen ground.",
    )
    rv_search_m: float = Field(
        15.0,
        gt=0.0,
        description="covered: how far ahead of a unit on seen ground, toward its goal, its "
        "rendezvous point may be, m (it drives there and waits).",
    )
    radius_m: float = Field(12.0, gt=0.0, description="Transfer range between two vehicles, m.")
    transfer_pct_per_s: float = Field(
        5.0, gt=0.0, description="Pump rate between a tanker and a vehicle, % of a tank per s."
    )
    on_time_s: float = Field(
        60.0,
        gt=0.0,
        description="A transfer that starts within this time of the request is a SUCCESS; "
        "later, a LATENCY (delayed); none (no tanker, or it was lost), a DENIAL.",
    )
    depots: tuple[DepotConfig, ...] = Field((), description="The depots.")
    threats: tuple[ThreatConfig, ...] = Field((), description="Threats on the ground.")
    target_height_m: float = Field(
        2.0, ge=0.0, description="Height of the point a threat must see on a vehicle, m."
    )
    event_hazard_per_s: float = Field(
        0.02,
        ge=0.0,
        description="Lethality of a threat a THREAT_VECTOR event places (one with position_m "
        "and radius_m: a scripted or injected event, a DIS detonation), per second of exposure.",
    )
    event_targets: Literal["all", "supply"] = Field(
        "all", description="What a threat an event places interdicts (as a threat's targets)."
    )

    @model_validator(mode="after")
    def _rules(self) -> ResupplyConfig:
        for name, items in (("depots", self.depots), ("threats", self.threats)):
            dup = first_duplicate([d.id for d in items])
            if dup is not None:
                raise ValueError(f"resupply.{name}: id {dup!r} is given twice; ids are unique")
        return self

    @property
    def physical(self) -> bool:
        """True for the rendezvous model."""
        return self.model == "rendezvous"
