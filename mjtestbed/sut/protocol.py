"""The system-under-test interface: observe (manifest, own telemetry) → command."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from mjtestbed.errors import TestbedError
from mjtestbed.terrain.heightmap import Heightmap

TRACK_GAUGE_M = 2.2
"""Track gauge used to turn ``tracks`` commands into speed and yaw rate, m."""


@dataclass(frozen=True)
class Command:
    """What a SUT asks of its vehicle for the next tick.

    Attributes:
        forward_mps: forward speed set-point, m/s (negative reverses); clipped to the platform.
        yaw_rate_rps: yaw-rate set-point, rad/s, positive counter-clockwise (ENU, about +z).
        request_resupply: True to ask the logistics kernel for a resupply this tick.
        waypoint_xy: instead of speeds, a world (x, y) point to drive toward, m; when set the
            kernel steers to it (turn on the spot beyond ~57° of heading error, slow down
            within a few metres) and ignores ``forward_mps`` and ``yaw_rate_rps``.
    """

    forward_mps: float = 0.0
    yaw_rate_rps: float = 0.0
    request_resupply: bool = False
    waypoint_xy: tuple[float, float] | None = None


STOP = Command()
"""Stand still, request nothing."""


@runtime_checkable
class Telemetry(Protocol):
    """The per-vehicle telemetry fields a SUT may read (physics, kinematic and wire share them)."""

    position_m: Any  # (x, y, z) ENU metres
    quat_wxyz: Any  # hull orientation (w, x, y, z)
    speed_mps: float
    slope_deg: float


@dataclass(frozen=True)
class MissionContext:
    """What a SUT knows before the run: the map, its analysis, start, goal and limits.

    Attributes:
        heightmap: the terrain.
        slope_deg: ``(rows, cols)`` float32 slope in degrees, row 0 north.
        classes: ``(rows, cols)`` uint8 :class:`~mjtestbed.enums.TerrainClass` codes.
        start_xy: world start (x, y), m.
        goal_xy: world goal (x, y), m.
        goal_radius_m: arrival radius, m.
        slope_max_deg: the NO_GO threshold θ_max, °.
        max_speed_mps: the platform's top speed, m/s.
        max_yaw_rate_rps: the platform's top yaw rate, rad/s.
        entity_id: the manifest id of the SUT's own vehicle.
        request_pct: fuel share below which the SUT asks for resupply, %.
        critical_fuel_pct: fuel share below which the vehicle's status is CRITICAL, %.
        scenario_id: the scenario id (an external SUT echoes it in its commands).
        seed: the episode seed.
        dt_s: the control period (one tick), s.
        max_ticks: the episode ends in TIMEOUT at this tick.
        platform: the vehicle's powertrain profile.
    """

    heightmap: Heightmap
    slope_deg: np.ndarray
    classes: np.ndarray
    start_xy: tuple[float, float]
    goal_xy: tuple[float, float]
    goal_radius_m: float
    slope_max_deg: float
    max_speed_mps: float
    max_yaw_rate_rps: float
    entity_id: str = "vehicle-0"
    request_pct: float = 10.0
    critical_fuel_pct: float = 20.0
    scenario_id: str = "scenario"
    seed: int = 0
    dt_s: float = 0.1
    max_ticks: int = 1500
    platform: str = "tracked_diesel"


@dataclass(frozen=True, eq=False)
class Reclassification:
    """Weather changed the terrain classes during the episode: a new terrain revision.

    The kernel hands it to a SUT's optional ``reclassify(event)`` before the SUT's next
    ``observe`` (a lockstep SUT gets it in that observation's ``reclassified`` field).

    Attributes:
        tick: the tick whose moisture update changed the classes.
        revision: the terrain revision, 1, 2, ... (0 is the map at tick 0).
        classes: ``(rows, cols)`` uint8 :class:`~mjtestbed.enums.TerrainClass` codes now.
        changed: flat (row-major) indices of the cells whose class changed, ascending.
        no_go_fraction: share of the map that is NO_GO now.
    """

    tick: int
    revision: int
    classes: np.ndarray
    changed: np.ndarray
    no_go_fraction: float

    def record(self) -> dict[str, Any]:
        """The summary's line: ``tick``, ``revision``, ``changed_cells``, ``no_go_fraction``."""
        return {
            "tick": self.tick,
            "revision": self.revision,
            "changed_cells": int(self.changed.size),
            "no_go_fraction": self.no_go_fraction,
        }


class SutFault(TestbedError):
    """The SUT failed as a participant (late, gone, malformed): its episode ends ``SUT_FAULT``.

    Attributes:
        kind: a short name for the fault (``deadline``, ``disconnected``, ``exited``,
            ``connect_timeout``, ``start_timeout``, ``wrong_tick``, ``malformed``, ``invalid``,
            ``protocol``), used to count faults by reason.
    """

    def __init__(self, kind: str, detail: str) -> None:
        super().__init__(f"{kind}: {detail}")
        self.kind = kind


@runtime_checkable
class Sut(Protocol):
    """A planner under test. The kernel calls ``reset`` once, then ``observe`` every tick.

    Either may raise :class:`SutFault`; the kernel then ends the episode with ``SUT_FAULT``.
    Three optional methods: ``prepare()``, called before ``reset`` (a remote SUT connects there
    and learns its ``name``), ``reclassify(event: Reclassification)``, called when weather
    changed the terrain classes (before the next ``observe``), and ``finish(summary: dict)``,
    called with the episode summary.
    """

    name: str

    def reset(self, context: MissionContext) -> None:
        """Prepare for a new run (plan a route, clear state)."""

    def observe(self, manifest: Any, telemetry: Telemetry) -> Command:
        """Return the command for the next tick.

        Args:
            manifest: the latest :class:`~mjtestbed.icd.ScenarioManifest` (None before tick 0).
            telemetry: this SUT's own vehicle telemetry from the last physics step.
        """


def command_from_wire(c: Any) -> Command:
    """The :class:`Command` of a validated ICD ``SutCommand`` (any of its control modes).

    ``c`` is the pydantic model or its :mod:`mjtestbed.icd.fast` struct; validation left exactly
    one control mode complete.
    """
    if c.speed_mps is not None:
        return Command(float(c.speed_mps), float(c.yaw_rate_rps), c.request_resupply)
    if c.left_track_mps is not None:
        # Skid steer: forward = mean track speed, yaw = difference over the track gauge.
        fwd = 0.5 * (c.left_track_mps + c.right_track_mps)
        return Command(
            fwd, (c.right_track_mps - c.left_track_mps) / TRACK_GAUGE_M, c.request_resupply
        )
    tx, ty = c.waypoint_m
    return Command(request_resupply=c.request_resupply, waypoint_xy=(float(tx), float(ty)))


def yaw_from_quat_wxyz(q: Any) -> float:
    """Heading (yaw about +z, rad, 0 = east, counter-clockwise) of a (w, x, y, z) quaternion."""
    w, x, y, z = map(float, q)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


_MISSING = object()


class _EntityIndex:
    """The entries of one manifest by id, filled in as far as lookups have scanned: a lead
    found first costs one step, and a fleet whose every unit looks itself up costs one pass."""

    def __init__(self, manifest: Any) -> None:
        self.manifest = manifest
        self._entities = iter(getattr(manifest, "entities", ()))
        self._seen: dict[str, Any] = {}

    def get(self, entity_id: str) -> Any | None:
        found = self._seen.get(entity_id)
        if found is not None:
            return found
        for ent in self._entities:
            key = getattr(ent, "entity_id", _MISSING)  # a telemetry entry's, else a manifest's
            key = str(getattr(ent, "id", None) if key is _MISSING else key)
            self._seen.setdefault(key, ent)  # the first entry of an id, as a scan finds it
            if key == entity_id:
                return self._seen[key]
        return None


_last_index = _EntityIndex(None)
"""The index of the last manifest looked into (each unit of a fleet looks into the same one)."""


def own_entity(manifest: Any, entity_id: str) -> Any | None:
    """The manifest entry of ``entity_id``, or None when absent (or no manifest yet)."""
    global _last_index
    if manifest is None:
        return None
    index = _last_index  # one read: a thread that swaps it in between is harmless
    if index.manifest is not manifest:
        index = _last_index = _EntityIndex(manifest)
    return index.get(entity_id)
