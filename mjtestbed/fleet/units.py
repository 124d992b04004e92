"""The vehicles of one kernel world: where each starts, where it goes, and how it fared.

A world without a fleet has one unit, the SUT's vehicle ``vehicle-0`` at the scenario's start
and goal. A fleet (:mod:`mjtestbed.fleet.config`) has one unit per ``[[fleet.units]]`` entry,
placed by its spawn rule on this world's terrain (:func:`plan_units`). Each :class:`Unit` keeps
its own figures (distance, slip, hull contacts, fuel burnt and delivered) and outcome.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mjtestbed.enums import EpisodeOutcome, TerrainClass
from mjtestbed.errors import ConfigError, SamplingError
from mjtestbed.fleet.config import FleetConfig, UnitConfig

UNIT_STREAM = 16
"""Spawn-key head of the units' own streams: unit ``i`` draws from ``SeedSequence(seed,
spawn_key=(16, i))``, independent of the scenario's streams (keys 0-3) and of other units."""


@dataclass
class Unit:
    """One vehicle of a world: its plan and its figures so far.

    Attributes:
        id: entity id.
        role: ``manoeuvre`` (a planner drives it) or ``follower``.
        start: spawn pose (x, y, heading_rad).
        goal_xy: where it must arrive, m.
        follow: index of the unit a follower keeps behind (None for manoeuvre units).
        rank: a follower's place behind its leader (1 = right behind).
        platform: powertrain profile name.
        fuel_pct: fuel at spawn, % (None: the logistics default).
        sut_name: built-in planner of a manoeuvre unit (None: the world's SUT).
        home: a tanker's home depot.
        cargo_pct: a tanker's cargo capacity, % of a tank.
        interdicted: a threat stopped it.
    """

    id: str
    role: str = "manoeuvre"
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    goal_xy: tuple[float, float] = (0.0, 0.0)
    follow: int | None = None
    rank: int = 0
    platform: str | None = None
    fuel_pct: float | None = None
    sut_name: str | None = None
    home: str | None = None
    cargo_pct: float = 0.0
    interdicted: bool = False
    sut: Any = None
    request_pct: float = 0.0
    outcome: EpisodeOutcome | None = None
    reason: str = ""
    end_tick: int | None = None
    arrival_fuel_pct: float | None = None
    distance_m: float = 0.0
    slip_sum: float = 0.0
    slip_n: int = 0
    hull_collisions: int = 0
    in_collision: bool = False
    burn_total_pct: float = 0.0
    refill_total_pct: float = 0.0
    services: dict[str, int] = field(
        default_factory=lambda: {"success": 0, "denial": 0, "latency": 0}
    )

    @property
    def mean_slip(self) -> float:
        """Mean track slip over the ticks it drove (0..1)."""
        return self.slip_sum / self.slip_n if self.slip_n else 0.0

    def end(self, outcome: EpisodeOutcome, reason: str, tick: int) -> None:
        """Record the unit's outcome (once)."""
        if self.outcome is None:
            self.outcome, self.reason, self.end_tick = outcome, reason, tick

    def summary(self) -> dict[str, Any]:
        """The unit's line of the episode summary (``vehicles``)."""
        return {
            "id": self.id,
            "role": self.role,
            "platform": self.platform,
            "outcome": self.outcome.value if self.outcome else None,
            "reason": self.reason,
            "ticks": self.end_tick,
            "fuel_on_arrival_pct": self.arrival_fuel_pct,
            "distance_m": self.distance_m,
            "service": dict(self.services),
            "hull_collisions": self.hull_collisions,
            "mean_slip": self.mean_slip,
            "burn_total_pct": self.burn_total_pct,
            "refill_total_pct": self.refill_total_pct,
            "start_xy": (self.start[0], self.start[1]),
            "goal_xy": self.goal_xy,
        }


def plan_units(fleet: FleetConfig, scenario: Any, *, clearance_m: float, min_distance_m: float):
    """The units of ``fleet`` placed on ``scenario``'s terrain, in config order.

    Args:
        fleet: the fleet (``fleet.active``).
        scenario: the world's :class:`~mjtestbed.kernel.scenario.Scenario`.
        clearance_m, min_distance_m: the mission's sampling rules, for sampled units.

    Raises:
        ConfigError: a spawn or goal the terrain cannot satisfy (off the map, on NO_GO, or no
            admissible pair to draw), naming the unit and the rule.
    """
    units = fleet.units or ()
    ids = [u.id for u in units]
    on_start_line = 0
    ranks: dict[str, int] = {}
    out = []
    samplers: dict[str, Any] = {}  # the world's one sampler, built when a unit is sampled
    for i, u in enumerate(units):
        start, goal = _place(
            u, i, scenario, fleet.spacing_m, on_start_line, clearance_m, min_distance_m, samplers
        )
        if u.spawn == "start" and u.role != "tanker":
            on_start_line += 1
        follow = ids.index(u.follow) if u.follow is not None else None
        rank = 0
        if u.follow is not None:
            ranks[u.follow] = rank = ranks.get(u.follow, 0) + 1
        out.append(
            Unit(
                id=u.id,
                role=u.role,
                start=start,
                goal_xy=goal,
                follow=follow,
                rank=rank,
                platform=u.platform,
                fuel_pct=u.fuel_pct,
                sut_name=u.sut,
                home=u.home,
                cargo_pct=u.cargo_pct if u.role == "tanker" else 0.0,
            )
        )
    for unit in out:  # a follower's goal is its leader's
        if unit.follow is not None:
            unit.goal_xy = out[unit.follow].goal_xy
    return out


def _place(
    u: UnitConfig,
    i: int,
    sc: Any,
    spacing_m: float,
    k: int,
    clearance_m: float,
    min_distance_m: float,
    samplers: dict[str, Any],
) -> tuple[tuple[float, float, float], tuple[float, float]]:
    """Spawn pose and goal of unit ``u`` (the ``i``-th; ``k`` units already on the start line)."""
    who = f"fleet.units[{i}] (id {u.id!r})"
    x0, y0, yaw = sc.start_xy[0], sc.start_xy[1], sc.start_yaw_rad
    if u.role == "tanker":  # placed at its home depot by the resupply model
        return (x0, y0, yaw), (float(sc.goal_xy[0]), float(sc.goal_xy[1]))
    if u.spawn == "sampled":
        from mjtestbed.terrain.sampling import TerrainSampler

        rng = np.random.default_rng(
            np.random.SeedSequence(sc.streams.seed, spawn_key=(UNIT_STREAM, i))
        )
        if "world" not in samplers:
            samplers["world"] = TerrainSampler(sc.heightmap, sc.analysis, clearance_m=clearance_m)
        sampler = samplers["world"]
        try:
            start, goal = sampler.start_goal(
                rng,
                start_classes=(TerrainClass.MOBILITY_CORRIDOR,),
                goal_classes=(TerrainClass.KEY_TERRAIN,),
                min_distance_m=min_distance_m,
            )
        except SamplingError as exc:
            raise ConfigError(
                f"{who}: spawn='sampled' cannot be met on this terrain: {exc}"
            ) from None
        heading = math.atan2(goal[1] - start[1], goal[0] - start[0])
        return (float(start[0]), float(start[1]), heading), (float(goal[0]), float(goal[1]))
    if u.spawn == "start":
        x, y = x0 - k * spacing_m * math.cos(yaw), y0 - k * spacing_m * math.sin(yaw)
        check_ground(
            sc, (x, y), f"{who}: spawn='start' places it {k * spacing_m:g} m behind the start"
        )
        pose = (x, y, yaw)
    else:
        check_ground(sc, u.spawn, f"{who}: spawn={tuple(u.spawn)}")
        pose = (float(u.spawn[0]), float(u.spawn[1]), yaw)
    if u.goal == "goal":
        goal = (float(sc.goal_xy[0]), float(sc.goal_xy[1]))
    else:
        check_ground(sc, u.goal, f"{who}: goal={tuple(u.goal)}")  # type: ignore[arg-type]
        goal = (float(u.goal[0]), float(u.goal[1]))  # type: ignore[index]
    if u.spawn != "start":  # face the goal
        pose = (pose[0], pose[1], math.atan2(goal[1] - pose[1], goal[0] - pose[0]))
    return pose, goal


def check_ground(sc: Any, xy: Any, what: str) -> None:
    """Raise ConfigError unless ``xy`` is on the map and on traversable ground."""
    hm = sc.heightmap
    x, y = float(xy[0]), float(xy[1])
    ex0, ey0, ex1, ey1 = hm.extent_m
    if not (ex0 <= x <= ex1 and ey0 <= y <= ey1):
        raise ConfigError(
            f"{what}: ({x:.1f}, {y:.1f}) is outside the map "
            f"({ex0:.0f}..{ex1:.0f}, {ey0:.0f}..{ey1:.0f}) m"
        )
    cls = sc.analysis.classes[cell_of(hm, (x, y))]
    if cls == TerrainClass.NO_GO:
        raise ConfigError(
            f"{what}: ({x:.1f}, {y:.1f}) is on NO_GO ground; a vehicle cannot stand there"
        )


def mission_outcome(fleet: FleetConfig, units: list[Unit]) -> tuple[EpisodeOutcome, str]:
    """The mission's outcome by the fleet's rule, once every unit has its own.

    ``all``: COMPLETED when every unit arrived; ``k_of_n``: when at least ``k`` did; ``unit``:
    when the named unit did. Otherwise the outcome of the first unit (in fleet order, the named
    one for ``unit``) that did not arrive.
    """
    units = [u for u in units if u.role != "tanker"]  # tankers serve the mission, not in it
    done = [u for u in units if u.outcome is EpisodeOutcome.COMPLETED]
    failed = [u for u in units if u.outcome is not EpisodeOutcome.COMPLETED]
    n = len(units)
    if fleet.mission == "unit":
        named = next(u for u in units if u.id == fleet.unit)
        if named.outcome is EpisodeOutcome.COMPLETED:
            return (
                EpisodeOutcome.COMPLETED,
                f"unit {named.id!r} reached its goal ({len(done)} of {n} arrived)",
            )
        return named.outcome, f"unit {named.id!r}: {named.reason} ({len(done)} of {n} arrived)"  # type: ignore[return-value]
    need = n if fleet.mission == "all" else int(fleet.k or n)
    if len(done) >= need:
        return (
            EpisodeOutcome.COMPLETED,
            f"{len(done)} of {n} units reached their goals (needed {need})",
        )
    first = failed[0]
    return first.outcome, (  # type: ignore[return-value]
        f"{len(done)} of {n} units reached their goals (needed {need}); "
        f"first short: unit {first.id!r}, {first.reason}"
    )


def cell_of(hm: Any, xy: tuple[float, float]) -> tuple[int, int]:
    """The nearest ``(row, col)`` of world ``xy`` on ``hm``, clamped to the grid."""
    rows, cols = hm.shape
    r, c = hm.xy_to_rc(xy[0], xy[1])
    return min(max(round(float(r)), 0), rows - 1), min(max(round(float(c)), 0), cols - 1)
