"""The ``[fleet]`` of an episode config: independent vehicles, each with its own fate.

Without a fleet an episode holds one vehicle, the SUT's (``vehicle-0``), and perhaps a
convoy trailing it (``entities``). With ``[[fleet.units]]`` every unit is a vehicle of its own
in the physics backend (a body of the same MuJoCo model under ``mujoco``, so units collide):
its platform (powertrain profile), spawn rule, goal, fuel, planner, status and outcome. A
``follower`` unit drives itself behind the unit it follows (gap keeping and speed matching on
that unit's trail). The mission outcome follows a rule over the units' outcomes.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from mjtestbed.errors import ConfigError
from mjtestbed.logistics.energy import get_profile

_FROZEN = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

Point = tuple[float, float]


def first_duplicate(ids: list[str]) -> str | None:
    """The first id (in sorted order) given more than once, or None."""
    dup = sorted({i for i in ids if ids.count(i) > 1})
    return dup[0] if dup else None


class UnitConfig(BaseModel):
    """One vehicle of the fleet."""

    model_config = _FROZEN

    id: str = Field(
        pattern=r"^[A-Za-z0-9_.-]{1,64}$", description="Unit id (the manifest entity id)."
    )
    platform: str = Field(
        "tracked_diesel", description="Powertrain profile (logistics/data/powertrains.toml)."
    )
    role: Literal["manoeuvre", "follower", "tanker"] = Field(
        "manoeuvre",
        description="manoeuvre: its planner drives it to its goal; follower: it keeps its gap "
        "behind the unit named by follow; tanker: it carries fuel from its home depot to "
        "units that ask for it (resupply.model = 'rendezvous').",
    )
    home: str | None = Field(None, description="A tanker's home depot (resupply.depots id).")
    cargo_pct: float = Field(
        400.0, gt=0.0, description="A tanker's cargo capacity, % of a vehicle's tank."
    )
    follow: str | None = Field(None, description="The unit a follower drives behind.")
    sut: Literal["greedy", "replanning", "risk_aware", "direct", "external"] | None = Field(
        None,
        description="Planner of a manoeuvre unit: a built-in one, or external (the SUT given "
        "to the kernel, e.g. over lockstep protocol 2, commands it with the first unit); "
        "default: the config's sut (the first unit: the kernel's SUT).",
    )
    spawn: Literal["start", "sampled"] | Point = Field(
        "start",
        description="start: the scenario's start, the k-th unit so placed k gaps behind it on "
        "the start heading; sampled: a corridor cell drawn with the goal from the unit's own "
        "stream; or (x, y), m.",
    )
    goal: Literal["goal", "sampled"] | Point = Field(
        "goal", description="goal: the scenario's goal; sampled (with spawn sampled); or (x, y)."
    )
    fuel_pct: float | None = Field(
        None, ge=0.0, le=100.0, description="Fuel at spawn, % (default: logistics')."
    )

    @model_validator(mode="after")
    def _rules(self) -> UnitConfig:
        try:
            get_profile(self.platform)
        except ConfigError as exc:
            raise ValueError(f"unit {self.id!r}: platform {exc}") from None
        if self.role == "follower" and self.follow is None:
            raise ValueError(f"unit {self.id!r}: role='follower' needs follow = <unit id>")
        if self.role != "follower" and self.follow is not None:
            raise ValueError(f"unit {self.id!r}: follow is for role='follower' only")
        if self.follow == self.id:
            raise ValueError(f"unit {self.id!r} cannot follow itself")
        if (self.role == "tanker") != (self.home is not None):
            raise ValueError(f"unit {self.id!r}: a tanker (and only a tanker) has a home depot")
        if (self.spawn == "sampled") != (self.goal == "sampled"):
            raise ValueError(
                f"unit {self.id!r}: spawn='sampled' and goal='sampled' go together "
                "(a start and a goal are drawn as a pair)"
            )
        return self


class FleetConfig(BaseModel):
    """The fleet: its units and the mission rule over their outcomes."""

    model_config = _FROZEN

    units: tuple[UnitConfig, ...] | None = Field(
        None, description="The vehicles; None: one vehicle, the SUT's (and its convoy)."
    )
    mission: Literal["all", "k_of_n", "unit"] = Field(
        "all",
        description="all: every unit arrives; k_of_n: at least k arrive; unit: the named unit "
        "arrives.",
    )
    k: int | None = Field(None, ge=1, description="k of k_of_n.")
    unit: str | None = Field(None, description="The unit the rule 'unit' names.")
    spacing_m: float = Field(
        15.0, gt=0.0, description="Gap between consecutive vehicles on a trail or a start line, m."
    )
    lead_speed_factor: float = Field(
        0.8,
        gt=0.0,
        le=1.0,
        description="A unit that others follow drives at most this share of the top speed, so "
        "its followers have speed in hand to close up after a slope or a bend.",
    )

    @model_validator(mode="after")
    def _rules(self) -> FleetConfig:
        if self.units is None:
            return self
        if not self.units:
            raise ValueError("fleet.units is empty: a fleet needs at least one vehicle")
        ids = [u.id for u in self.units]
        dup = first_duplicate(ids)
        if dup is not None:
            raise ValueError(f"fleet.units: id {dup!r} is given to two units; ids are unique")
        if "goal" in ids:
            raise ValueError("fleet.units: id 'goal' is the goal marker's; choose another")
        for u in self.units:
            if u.follow is not None and u.follow not in ids:
                raise ValueError(f"unit {u.id!r} follows {u.follow!r}, which is not a unit")
            if u.follow is not None:
                lead = self.units[ids.index(u.follow)]
                if lead.role != "manoeuvre":
                    raise ValueError(
                        f"unit {u.id!r} follows {u.follow!r}, a {lead.role}: follow a "
                        "manoeuvre unit, at the head of its column"
                    )
        if self.mission == "k_of_n":
            if self.k is None or self.k > len(ids):
                raise ValueError(f"fleet.k={self.k} must be set and within 1..{len(ids)}")
        if all(u.role == "tanker" for u in self.units):
            raise ValueError("fleet.units: a fleet of tankers alone has no mission")
        if self.mission == "unit" and self.unit not in ids:
            raise ValueError(f"fleet.unit={self.unit!r} must name a unit of the fleet")
        return self

    @property
    def active(self) -> bool:
        """True when the config holds a fleet (``units`` given)."""
        return self.units is not None
