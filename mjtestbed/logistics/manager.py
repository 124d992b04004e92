"""LogisticsManager: per-entity fuel, ammo and status, terrain-coupled burn and resupply trials.

The kernel drives it once per tick::

    lm = LogisticsManager(config, constraints, rng=seed_seq_child)
    lm.add_entity("ugv0")
    lm.request_service("ugv0", tick)                  # when the SUT asks for resupply
    lm.tick(tick, {"ugv0": (speed_mps, slope_deg)})   # every tick, every entity
    lm.state("ugv0")                                  # fuel_pct, ammo, status for the manifest

Within ``tick(t)`` the order is fixed: deliveries due at ``t`` first, then the burn
(``consumption`` + the constraint table's fuel leak), then the status update. Status is
DISABLED when fuel is 0 (terminal: no burn, no service, pending deliveries cancelled), else
RESUPPLYING while a LATENCY delivery is pending, else CRITICAL below ``critical_fuel_pct`` or
while immobilised, else NOMINAL. Random draws happen only in ``request_service`` and only for an
engaged trial, so the outcome log is a function of the seed and the order of the kernel's calls.
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal, NamedTuple

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

from mjtestbed.enums import OperationalStatus, ServiceOutcome
from mjtestbed.errors import ConfigError
from mjtestbed.logistics.constraints import ConstraintManager
from mjtestbed.logistics.energy import (
    DEFAULT_PROFILE,
    MAX_SLOPE_DEG,
    PowertrainProfile,
    burn_unchecked,
    get_profile,
)
from mjtestbed.logistics.kernels import below, burn_tick
from mjtestbed.logistics.service import resupply_trial
from mjtestbed.runtime.tomlio import read_toml, validate

log = logging.getLogger(__name__)

FUEL_MAX_PCT = 100.0


class LogisticsConfig(BaseModel):
    """Logistics parameters shared by every entity (per-entity overrides in ``add_entity``)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    r_base: float = Field(
        0.01, ge=0.0, description="R_base of eq. 5: fuel-% per (m/s) per tick on flat ground."
    )
    profile: str = Field(DEFAULT_PROFILE, description="Powertrain profile name (energy.py).")
    idle_burn_pct_per_tick: float = Field(
        0.0, ge=0.0, description="Burn every tick regardless of speed, fuel-% per tick."
    )
    critical_fuel_pct: float = Field(
        20.0, ge=0.0, le=100.0, description="Below this fuel-% the status is CRITICAL."
    )
    initial_fuel_pct: float = Field(100.0, ge=0.0, le=100.0, description="Fuel at spawn, %.")
    initial_ammo: int = Field(100, ge=0, description="Ammunition at spawn, rounds.")
    refill_fuel_pct: float = Field(
        100.0, ge=0.0, le=100.0, description="A delivered service fills fuel up to this %."
    )
    refill_ammo: int = Field(100, ge=0, description="A delivered service fills ammo up to this.")
    denial_cooldown_ticks: int = Field(
        50, ge=0, description="Ticks after a DENIAL during which new requests are rejected."
    )

    @field_validator("profile")
    @classmethod
    def _known_profile(cls, name: str) -> str:
        get_profile(name)
        return name

    @classmethod
    def from_toml(cls, path: str | Path, table: str | None = "logistics") -> LogisticsConfig:
        """Load from a TOML file, from ``[table]`` (or the whole file when ``table`` is None).

        Raises:
            ConfigError: the file is missing, not TOML, or breaks a field rule.
        """
        raw = read_toml(path)
        data = raw.get(table, {}) if table is not None else raw
        return validate(cls, data, f"{path}" + (f" [{table}]" if table else ""))


class Motion(NamedTuple):
    """What the kernel reports for one entity in one tick."""

    speed_mps: float
    slope_deg: float
    immobilised: bool = False


class EntityLogistics(BaseModel):
    """Snapshot of one entity's logistic state (manifest fields ``fuel``, ``ammo``, ``status``)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    entity_id: str = Field(description="Entity id.")
    fuel_pct: float = Field(ge=0.0, le=100.0, description="Fuel, % of tank.")
    ammo: int = Field(ge=0, description="Ammunition, rounds.")
    status: OperationalStatus = Field(description="Operational status.")
    pending_delivery_tick: int | None = Field(description="Tick a LATENCY delivery arrives.")
    cooldown_until_tick: int | None = Field(description="Requests before this tick are rejected.")


EventKind = Literal["SERVICE", "DELIVERY", "REJECTED", "CANCELLED", "STATUS", "TRANSFER"]


class LogisticsEvent(BaseModel):
    """One entry of the outcome log."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    tick: int = Field(description="Tick of the entry.")
    entity_id: str = Field(description="Entity id.")
    kind: EventKind = Field(description="What happened.")
    outcome: ServiceOutcome | None = Field(None, description="Trial outcome (SERVICE only).")
    reason: str = Field(description="Why, in words.")
    interdiction_p: float | None = Field(None, description="p used by the trial (SERVICE only).")
    due_tick: int | None = Field(None, description="Delivery tick of a LATENCY outcome.")
    fuel_pct: float = Field(description="Fuel after the entry, %.")
    status: OperationalStatus = Field(description="Status after the entry.")


class LogisticsColumns(NamedTuple):
    """Every entity's manifest fields (fuel, ammo, status) as columns in registration order."""

    entity_ids: list[str]
    fuel_pct: np.ndarray  # float64
    ammo: np.ndarray  # int64
    status: list[OperationalStatus]


# Status as an integer for the vectorised tick (same order as the checks of `_status_of`).
_STATUS_CODE = {
    OperationalStatus.DISABLED: 0,
    OperationalStatus.RESUPPLYING: 1,
    OperationalStatus.CRITICAL: 2,
    OperationalStatus.NOMINAL: 3,
}
_STATUS_OF_CODE = np.array(sorted(_STATUS_CODE, key=_STATUS_CODE.__getitem__), dtype=object)
_NO_SOIL = np.zeros(0)  # the compiled tick's soil term on firm ground
_LOADED: list[bool] = []


def _load_kernels() -> None:
    """Run the compiled passes once on one DISABLED entity (nothing to do), with the types the
    tick gives them: the first manager of a process loads them from numba's cache (or compiles
    them) when it is made, not in its first tick, which a live session paces."""
    if _LOADED:
        return
    one, flag, index = np.zeros(1), np.zeros(1, dtype=bool), np.zeros(1, dtype=np.int64)
    code, due = np.zeros(1, dtype=np.int64), np.full(1, math.inf)
    charged = np.zeros(1)
    burn_tick(0, one, one, flag, _NO_SOIL, code, due, flag, flag, one, np.ones(1),
              0.0, 0.0, 0.0, 0.0, MAX_SLOPE_DEG, one, flag, one, charged, index, flag)  # fmt: skip
    below(one, code, 0.0, index)
    _LOADED.append(True)


class _Entity:
    """One entity's state; its fuel, ammo and immobilised flag are its row of the manager's
    arrays (the vectorised tick reads and writes them for every entity at once)."""

    __slots__ = (
        "_m",
        "cooldown_until",
        "entity_id",
        "index",
        "pending_due",
        "pending_requested",
        "profile",
        "status",
        "waiting",
    )

    def __init__(
        self, manager: LogisticsManager, entity_id: str, profile: PowertrainProfile, index: int
    ) -> None:
        self._m = manager
        self.entity_id = entity_id
        self.profile = profile
        self.index = index  # registration order
        self.status = OperationalStatus.NOMINAL
        self.pending_due: int | None = None
        self.pending_requested: int | None = None
        self.cooldown_until: int | None = None
        self.waiting = False  # held for a rendezvous (RESUPPLYING without a due delivery)

    @property
    def fuel_pct(self) -> float:
        return float(self._m._fuel[self.index])

    @fuel_pct.setter
    def fuel_pct(self, value: float) -> None:
        self._m._fuel[self.index] = value

    @property
    def ammo(self) -> int:
        return int(self._m._ammo[self.index])

    @ammo.setter
    def ammo(self, value: int) -> None:
        self._m._ammo[self.index] = value

    @property
    def immobilised(self) -> bool:
        return bool(self._m._immob[self.index])

    @immobilised.setter
    def immobilised(self, value: bool) -> None:
        self._m._immob[self.index] = value


class LogisticsManager:
    """Ground truth of fuel, ammo and status for every entity.

    Args:
        config: logistics parameters; ``None`` uses the defaults.
        constraints: where interdiction p, δ and the fuel leak come from; ``None`` makes a
            ConstraintManager over the shipped table (LOW, permissive).
        rng: generator (or seed) for service trials; give it its own SeedSequence child.
    """

    def __init__(
        self,
        config: LogisticsConfig | None = None,
        constraints: ConstraintManager | None = None,
        rng: np.random.Generator | int | None = None,
    ) -> None:
        self.config = config if config is not None else LogisticsConfig()
        self.constraints = constraints if constraints is not None else ConstraintManager()
        self._rng = np.random.default_rng(rng)
        self._entities: dict[str, _Entity] = {}
        self._list: list[_Entity] = []  # registration order
        self._index: dict[str, int] = {}
        self._rate_scale = np.zeros(0)  # per entity, from its profile
        self._slope_ref = np.ones(0)
        self._curve = np.zeros(0, dtype=bool)  # the profile has a state-of-charge curve
        # Kept in step with each entity by `_sync`: its status code and the tick its delivery
        # is due (inf when none), so the tick reads them without a pass over the entities.
        self._code = np.zeros(0, dtype=np.int64)
        self._due = np.zeros(0)
        self._wait = np.zeros(0, dtype=bool)
        # Each entity's fuel, ammo and immobilised flag (its _Entity reads and writes its row).
        self._fuel = np.zeros(0)
        self._ammo = np.zeros(0, dtype=np.int64)
        self._immob = np.zeros(0, dtype=bool)
        # The compiled tick's work lists (see kernels.burn_tick), one slot per entity.
        self._todo = np.zeros(0, dtype=np.int64)
        self._todo_slow = np.zeros(0, dtype=bool)
        self._new_fuel = np.zeros(0)
        self._low = np.zeros(0, dtype=np.int64)
        self._log: list[LogisticsEvent] = []
        self._tick_burn = np.zeros(0)  # what the last tick charged each entity (see tick_burns)
        _load_kernels()

    # -- entities -------------------------------------------------------------------------

    def add_entity(
        self,
        entity_id: str,
        *,
        fuel_pct: float | None = None,
        ammo: int | None = None,
        profile: str | PowertrainProfile | None = None,
        tick: int = 0,
    ) -> EntityLogistics:
        """Register an entity; values default to the config's.

        Raises:
            ConfigError: the id is taken, fuel is outside [0, 100] or ammo is negative.
        """
        if entity_id in self._entities:
            raise ConfigError(f"entity_id={entity_id!r} is already registered")
        fuel = self.config.initial_fuel_pct if fuel_pct is None else float(fuel_pct)
        if not 0.0 <= fuel <= FUEL_MAX_PCT:
            raise ConfigError(f"fuel_pct={fuel} is outside [0.0, 100.0]")
        rounds = self.config.initial_ammo if ammo is None else int(ammo)
        if rounds < 0:
            raise ConfigError(f"ammo={rounds} is below 0")
        prof = get_profile(profile if profile is not None else self.config.profile)
        ent = _Entity(self, entity_id, prof, len(self._list))
        self._fuel = np.append(self._fuel, fuel)
        self._ammo = np.append(self._ammo, np.int64(rounds))
        self._immob = np.append(self._immob, False)
        ent.status = self._status_of(ent)
        self._entities[entity_id] = ent
        self._index[entity_id] = ent.index
        self._list.append(ent)
        self._rate_scale = np.append(self._rate_scale, prof.rate_scale)
        self._slope_ref = np.append(self._slope_ref, prof.slope_ref_deg)
        self._curve = np.append(self._curve, bool(prof.soc_curve))
        self._code = np.append(self._code, 0)
        self._due = np.append(self._due, math.inf)
        self._wait = np.append(self._wait, False)
        self._sync(ent)
        return self.state(entity_id)

    @property
    def entity_ids(self) -> list[str]:
        """Registered ids in registration order."""
        return list(self._entities)

    def state(self, entity_id: str) -> EntityLogistics:
        """Snapshot of one entity.

        Raises:
            ConfigError: unknown entity.
        """
        e = self._get(entity_id)
        return EntityLogistics(
            entity_id=e.entity_id,
            fuel_pct=e.fuel_pct,
            ammo=e.ammo,
            status=e.status,
            pending_delivery_tick=e.pending_due,
            cooldown_until_tick=e.cooldown_until,
        )

    def states(self) -> dict[str, EntityLogistics]:
        """Snapshots of all entities, in registration order."""
        return {eid: self.state(eid) for eid in self._entities}

    def fuel_pct(self, entity_id: str) -> float:
        """Fuel of one entity, % (no snapshot is built: for the kernel's hot path).

        Raises:
            ConfigError: unknown entity.
        """
        return self._get(entity_id).fuel_pct

    def status(self, entity_id: str) -> OperationalStatus:
        """Status of one entity (no snapshot is built).

        Raises:
            ConfigError: unknown entity.
        """
        return self._get(entity_id).status

    def disabled(self) -> np.ndarray:
        """Whether each entity is DISABLED, in registration order (a new bool array)."""
        return self._code == _STATUS_CODE[OperationalStatus.DISABLED]

    def may_request(self, below_pct: float, tick: int) -> list[str]:
        """Ids, in registration order, of the entities with fuel below ``below_pct`` that may ask
        for resupply at ``tick``: not DISABLED or RESUPPLYING, and not in a denial cooldown."""
        n = len(self._list)
        if self._todo.shape[0] != n:
            self._work_lists(n)
        m = below(self._fuel, self._code, float(below_pct), self._low)
        ents = self._list
        return [
            e.entity_id
            for e in map(ents.__getitem__, self._low[:m].tolist())
            if e.cooldown_until is None or tick >= e.cooldown_until
        ]

    def fuel_column(self) -> np.ndarray:
        """Every entity's fuel, %, in registration order (a new array)."""
        return self._fuel.copy()

    def tick_burns(self) -> np.ndarray:
        """What the last :meth:`tick_arrays` charged each entity, % (a new array in registration
        order): the burn of eq. 5 at the fuel it had before the tick, plus the leak; 0 for an
        entity that was DISABLED. A delivery that tick neither changes it nor is netted in."""
        return self._tick_burn.copy()

    def columns(self) -> LogisticsColumns:
        """Every entity's fuel, ammo and status as columns in registration order (new arrays
        and lists: no snapshots)."""
        return LogisticsColumns(
            entity_ids=list(self._entities),
            fuel_pct=self._fuel.copy(),
            ammo=self._ammo.copy(),
            status=_STATUS_OF_CODE[self._code].tolist(),
        )

    # -- the tick -------------------------------------------------------------------------

    def tick(
        self,
        tick: int,
        motion: Mapping[str, Motion | tuple[float, float] | tuple[float, float, bool]],
    ) -> list[LogisticsEvent]:
        """Advance every entity by one tick.

        Args:
            tick: the kernel's tick number (non-decreasing between calls).
            motion: ``{entity_id: (speed_mps, slope_deg[, immobilised])}``; an entity left out
                stood still on flat ground (idle burn and leak only).

        Returns:
            The log entries this tick produced (deliveries, cancellations, status changes).

        Raises:
            ConfigError: ``motion`` names an unknown entity or holds a non-finite value.
        """
        for eid in motion:
            if eid not in self._entities:
                raise ConfigError(f"motion names entity_id={eid!r}, which is not registered")
        n = len(self._entities)
        speed = np.zeros(n)
        slope = np.zeros(n)
        immobilised = np.zeros(n, dtype=bool)
        index = self._index
        for eid, m in motion.items():
            i = index[eid]
            speed[i], slope[i] = float(m[0]), float(m[1])
            immobilised[i] = len(m) > 2 and bool(m[2])
        return self.tick_arrays(tick, speed, slope, immobilised)

    def tick_arrays(
        self,
        tick: int,
        speed_mps: np.ndarray,
        slope_deg: np.ndarray,
        immobilised: np.ndarray | None = None,
        soil_term: np.ndarray | None = None,
    ) -> list[LogisticsEvent]:
        """:meth:`tick` with the motion of every entity as arrays in registration order.

        ``soil_term`` is each entity's soil ``ΔR/R_firm`` (see :func:`consumption`); None on
        firm ground or without soil (the paper's burn).

        The burn of entities whose profile has no state-of-charge curve is computed for all of
        them in one compiled pass (:func:`mjtestbed.logistics.kernels.burn_tick`: the same
        operations in the same order as :func:`burn_unchecked`, so the same bits); entities
        with a delivery due, a curve, or a status change go through the per-entity path in
        registration order, so the log is the same as one entity at a time.

        Raises:
            ConfigError: the arrays are not one value per entity, or a value of an entity that
                is not DISABLED is not finite.
        """
        ents = self._list
        n = len(ents)
        speed = np.asarray(speed_mps, dtype=np.float64)
        slope = np.asarray(slope_deg, dtype=np.float64)
        immob = np.zeros(n, dtype=bool) if immobilised is None else np.asarray(immobilised, bool)
        if speed.shape != (n,) or slope.shape != (n,) or immob.shape != (n,):
            raise ConfigError(
                f"motion arrays have shapes {speed.shape}, {slope.shape}, {immob.shape}; "
                f"each must be ({n},), one value per registered entity"
            )
        start = len(self._log)
        if n == 0:
            return []
        leak = self.constraints.table.fuel_leak_pct_per_tick
        cfg = self.config
        soil = _NO_SOIL
        if soil_term is not None:
            soil = np.asarray(soil_term, dtype=np.float64)
            if soil.shape != (n,) or not np.all(soil >= 0.0):
                self._check_motion(speed, slope)  # the motion's error comes first
                raise ConfigError(
                    f"soil_term has shape {soil.shape} or a value below 0; it must be ({n},) "
                    "values >= 0, one per registered entity"
                )
        if self._todo.shape[0] != n:
            self._work_lists(n)
        todo, todo_slow, new_fuel = self._todo, self._todo_slow, self._new_fuel
        charged = self._tick_burn
        # The entities whose burn needs no per-entity path: burnt at once (compiled), the others
        # (a delivery due now, a SoC curve, or a status change) listed in registration order.
        m = burn_tick(
            tick,
            speed,
            slope,
            immob,
            soil,
            self._code,
            self._due,
            self._curve,
            self._wait,
            self._rate_scale,
            self._slope_ref,
            float(cfg.r_base),
            float(cfg.idle_burn_pct_per_tick),
            float(leak),
            float(cfg.critical_fuel_pct),
            MAX_SLOPE_DEG,
            self._fuel,
            self._immob,
            new_fuel,
            charged,
            todo,
            todo_slow,
        )
        if m < 0:
            self._check_motion(speed, slope)
        for i, slow in zip(todo[:m].tolist(), todo_slow[:m].tolist(), strict=True):
            e = ents[i]
            if slow:
                args = (
                    cfg.r_base,
                    float(speed[i]),
                    float(slope[i]),
                    e.profile,
                    e.fuel_pct,
                    cfg.idle_burn_pct_per_tick,
                    0.0 if soil is _NO_SOIL else float(soil[i]),
                )
                b = burn_unchecked(*args)  # at the fuel before a delivery: what is charged
                charged[i] = b + leak
                if e.pending_due is not None and tick >= e.pending_due:
                    self._deliver(e, tick)
                    b = burn_unchecked(*args[:4], e.fuel_pct, *args[5:])  # at the new fuel
                e.immobilised = bool(immob[i])
                e.fuel_pct = max(0.0, e.fuel_pct - b - leak)
            else:
                e.fuel_pct = float(new_fuel[i])
                e.immobilised = bool(immob[i])
            self._update_status(e, tick)
        return self._log[start:]

    def _work_lists(self, n: int) -> None:
        """The compiled passes' work lists, one slot per entity (see :mod:`.kernels`)."""
        self._todo = np.empty(n, dtype=np.int64)
        self._todo_slow = np.empty(n, dtype=bool)
        self._new_fuel = np.empty(n)
        self._tick_burn = np.zeros(n)
        self._low = np.empty(n, dtype=np.int64)

    def _check_motion(self, speed: np.ndarray, slope: np.ndarray) -> None:
        """Refuse the first entity that is not DISABLED with a speed or slope not finite.

        Raises:
            ConfigError: names that entity and its values.
        """
        active = self._code != _STATUS_CODE[OperationalStatus.DISABLED]
        bad = active & ~(np.isfinite(speed) & np.isfinite(slope))
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ConfigError(
                f"motion[{self._list[i].entity_id!r}] speed_mps={float(speed[i])}, "
                f"slope_deg={float(slope[i])}: both must be finite"
            )

    # -- services -------------------------------------------------------------------------

    def request_service(self, entity_id: str, tick: int) -> LogisticsEvent:
        """Ask for resupply of one entity now.

        Permissive (interdiction not engaged): SUCCESS, no random draw. Engaged: one trial at the
        ConstraintManager's p: SUCCESS refills now, DENIAL delivers nothing and starts the
        cooldown, LATENCY delivers in ``tick(tick + δ)``. A request while DISABLED, while a
        delivery is pending or during a cooldown is REJECTED without a draw.

        Returns:
            The log entry (kind SERVICE or REJECTED).

        Raises:
            ConfigError: unknown entity.
        """
        e = self._get(entity_id)
        why = self.rejection(entity_id, tick)
        if why is not None:
            return self._record(e, tick, "REJECTED", reason=why)
        c = self.constraints
        engaged = c.interdiction_engaged
        p = c.interdiction_p
        outcome = resupply_trial(p, self._rng)
        level = c.threat_level.value
        due = None
        if outcome is ServiceOutcome.SUCCESS:
            self._refill(e)
            reason = (
                f"trial at p={p:g} ({level}): success, refilled now"
                if engaged and p > 0.0
                else f"permissive ({level}): always success, refilled now"
            )
        elif outcome is ServiceOutcome.DENIAL:
            e.cooldown_until = tick + self.config.denial_cooldown_ticks
            reason = (
                f"trial at p={p:g} ({level}): denied, nothing delivered, "
                f"cooldown until tick {e.cooldown_until}"
            )
        else:
            delta = c.table.latency_ticks
            due = tick + delta
            e.pending_due, e.pending_requested = due, tick
            reason = f"trial at p={p:g} ({level}): latency, delivery in {delta} ticks"
        entry = self._record(
            e, tick, "SERVICE", outcome=outcome, reason=reason, interdiction_p=p, due_tick=due
        )
        self._update_status(e, tick)
        return entry

    def rejection(self, entity_id: str, tick: int) -> str | None:
        """Why a request of ``entity_id`` at ``tick`` is refused without a trial (DISABLED, a
        delivery or a rendezvous already on its way, a denial cooldown), or None.

        Raises:
            ConfigError: unknown entity.
        """
        e = self._get(entity_id)
        if e.status is OperationalStatus.DISABLED:
            return "entity is DISABLED (fuel exhausted)"
        if e.pending_due is not None:
            return f"a delivery is already due at tick {e.pending_due}"
        if e.waiting:
            return "a tanker is already on its way"
        if e.cooldown_until is not None and tick < e.cooldown_until:
            return f"denial cooldown until tick {e.cooldown_until}"
        return None

    def reject(self, entity_id: str, tick: int, reason: str) -> LogisticsEvent:
        """Log a refused request (REJECTED, no trial)."""
        return self._record(self._get(entity_id), tick, "REJECTED", reason=reason)

    def hold(self, entity_id: str, tick: int, reason: str) -> None:
        """Mark an entity as waiting for a rendezvous: RESUPPLYING until :meth:`release`.

        Raises:
            ConfigError: unknown entity.
        """
        e = self._get(entity_id)
        e.waiting = True
        self._update_status(e, tick, why=reason)

    def release(self, entity_id: str, tick: int, reason: str) -> None:
        """End an entity's wait for a rendezvous (its status follows its fuel again)."""
        e = self._get(entity_id)
        e.waiting = False
        self._update_status(e, tick, why=reason)

    def note_service(
        self,
        entity_id: str,
        tick: int,
        outcome: ServiceOutcome,
        reason: str,
        *,
        cooldown_ticks: int = 0,
    ) -> LogisticsEvent:
        """Record how a request that was served elsewhere ended (a rendezvous), as a SERVICE
        entry with no trial; a DENIAL starts the denial cooldown of ``cooldown_ticks``.

        Raises:
            ConfigError: unknown entity.
        """
        e = self._get(entity_id)
        if outcome is ServiceOutcome.DENIAL and cooldown_ticks > 0:
            e.cooldown_until = tick + cooldown_ticks
        return self._record(e, tick, "SERVICE", outcome=outcome, reason=reason)

    def add_fuel(self, entity_id: str, amount_pct: float, tick: int, reason: str) -> float:
        """Pour up to ``amount_pct`` into an entity's tank (never past 100 %, nothing into a
        DISABLED tank); returns what went in, logged as a TRANSFER.

        Raises:
            ConfigError: unknown entity or a negative or non-finite amount.
        """
        if not (math.isfinite(amount_pct) and amount_pct >= 0.0):
            raise ConfigError(f"amount_pct={amount_pct!r} must be a finite number >= 0")
        e = self._get(entity_id)
        if e.status is OperationalStatus.DISABLED:
            return 0.0
        taken = min(amount_pct, FUEL_MAX_PCT - e.fuel_pct)
        if taken > 0.0:
            e.fuel_pct += taken
            self._record(e, tick, "TRANSFER", reason=reason)
            self._update_status(e, tick)
        return taken

    def expend_ammo(self, entity_id: str, rounds: int) -> int:
        """Use up to ``rounds`` of ammunition (never below 0); returns the rounds expended.

        Raises:
            ConfigError: unknown entity or negative ``rounds``.
        """
        if rounds < 0:
            raise ConfigError(f"rounds={rounds} is below 0")
        e = self._get(entity_id)
        used = min(rounds, e.ammo)
        e.ammo -= used
        return used

    # -- the log --------------------------------------------------------------------------

    @property
    def log(self) -> tuple[LogisticsEvent, ...]:
        """Every entry so far, in order."""
        return tuple(self._log)

    @property
    def log_size(self) -> int:
        """Entries so far (a mark for :meth:`entries_since`)."""
        return len(self._log)

    def entries_since(self, mark: int) -> list[LogisticsEvent]:
        """The entries logged after ``mark`` (a :attr:`log_size`), in order."""
        return self._log[mark:]

    def log_records(self) -> list[dict[str, Any]]:
        """The log as JSON-ready dicts."""
        return [entry.model_dump(mode="json") for entry in self._log]

    def outcome_counts(self) -> Counter[ServiceOutcome]:
        """How many SERVICE trials ended in each outcome."""
        return Counter(x.outcome for x in self._log if x.kind == "SERVICE" and x.outcome)

    # -- internals ------------------------------------------------------------------------

    def _get(self, entity_id: str) -> _Entity:
        try:
            return self._entities[entity_id]
        except KeyError:
            raise ConfigError(f"entity_id={entity_id!r} is not registered") from None

    def _refill(self, e: _Entity) -> None:
        e.fuel_pct = max(e.fuel_pct, self.config.refill_fuel_pct)
        e.ammo = max(e.ammo, self.config.refill_ammo)

    def _deliver(self, e: _Entity, tick: int) -> None:
        requested, due = e.pending_requested, e.pending_due
        e.pending_due = e.pending_requested = None
        self._refill(e)
        self._record(
            e,
            tick,
            "DELIVERY",
            outcome=ServiceOutcome.LATENCY,
            reason=f"latency delivery requested at tick {requested}, due at tick {due}",
            due_tick=due,
        )

    def _status_of(self, e: _Entity) -> OperationalStatus:
        if e.fuel_pct <= 0.0:
            return OperationalStatus.DISABLED
        if e.pending_due is not None or e.waiting:
            return OperationalStatus.RESUPPLYING
        if e.fuel_pct < self.config.critical_fuel_pct or e.immobilised:
            return OperationalStatus.CRITICAL
        return OperationalStatus.NOMINAL

    def _update_status(self, e: _Entity, tick: int, why: str | None = None) -> None:
        new = self._status_of(e)
        if new is OperationalStatus.DISABLED and e.pending_due is not None:
            due = e.pending_due
            e.pending_due = e.pending_requested = None
            self._record(
                e, tick, "CANCELLED", reason=f"ran dry before the delivery due at tick {due}"
            )
        if new is OperationalStatus.DISABLED:
            e.waiting = False
        if new is not e.status:
            old, e.status = e.status, new
            why = (
                why
                or {
                    OperationalStatus.DISABLED: "fuel exhausted",
                    OperationalStatus.RESUPPLYING: "waiting on a delivery",
                    OperationalStatus.CRITICAL: (
                        "immobilised"
                        if e.immobilised and e.fuel_pct >= self.config.critical_fuel_pct
                        else f"fuel below {self.config.critical_fuel_pct:g} %"
                    ),
                    OperationalStatus.NOMINAL: "fuel and mobility nominal",
                }[new]
            )
            self._record(e, tick, "STATUS", reason=f"{old.value} -> {new.value}: {why}")
        e.status = new
        self._sync(e)

    def _sync(self, e: _Entity) -> None:
        """Copy the entity's status and due delivery into the tick's arrays."""
        self._code[e.index] = _STATUS_CODE[e.status]
        self._due[e.index] = math.inf if e.pending_due is None else float(e.pending_due)
        self._wait[e.index] = e.waiting

    def _record(
        self, e: _Entity, tick: int, kind: EventKind, *, reason: str, **fields: Any
    ) -> LogisticsEvent:
        # Entries carry the status the entity has once the entry took effect.
        entry = LogisticsEvent(
            tick=tick,
            entity_id=e.entity_id,
            kind=kind,
            reason=reason,
            fuel_pct=e.fuel_pct,
            status=self._status_of(e) if kind != "CANCELLED" else OperationalStatus.DISABLED,
            **fields,
        )
        self._log.append(entry)
        return entry
