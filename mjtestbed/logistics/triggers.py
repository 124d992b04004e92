"""TriggerManager: injected events → commands on the ConstraintManager and the environment.

Rules are data (``data/triggers.toml``). The manager is a deterministic state machine: events
are queued by ``submit`` and applied by ``step(tick)`` in ``(event.tick, event_id)`` order once
their tick has come, whatever order or moment they arrived in. So an injector may publish a
whole timeline ahead of time and the episode is the same as if each event had arrived just in
time. An event that arrives after its tick is applied at the next ``step`` and counted as late;
a repeated ``event_id`` is counted and ignored; an event no rule matches is counted and logged
as unknown. None of these is an error.
"""

from __future__ import annotations

import heapq
import logging
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Self

from pydantic import BaseModel, ConfigDict, Field, model_validator

from mjtestbed.enums import CommandType, EventTopic, ThreatLevel
from mjtestbed.errors import TestbedError
from mjtestbed.icd import Event
from mjtestbed.logistics.constraints import ConstraintManager
from mjtestbed.logistics.shipped import shipped_path
from mjtestbed.runtime.tomlio import read_toml, validate

log = logging.getLogger(__name__)

DEFAULT_RULES_FILE = "triggers.toml"
DEFAULT_VISIBILITY_M = 10_000.0
DEFAULT_FOG_DENSITY = 0.0


class TriggerRule(BaseModel):
    """One rule: events of type ``event`` (optionally on ``topic``) emit ``command``."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    event: str = Field(
        pattern=r"^[A-Z][A-Z0-9]*(_[A-Z0-9]+)*$", description="Upper-snake event type matched."
    )
    topic: EventTopic | None = Field(None, description="Match only on this topic.")
    command: CommandType = Field(description="Command emitted.")
    level: ThreatLevel | None = Field(None, description="SET_THREAT: the new level.")
    shift: int | None = Field(None, description="SET_THREAT: levels up (+) or down (-).")
    engage: bool = Field(True, description="LOGISTICS_FRICTION: engage (true) or release.")
    interdiction_p: float | None = Field(
        None, ge=0.0, le=1.0, description="LOGISTICS_FRICTION: p overriding the table."
    )
    visibility_m: float | None = Field(
        None, gt=0.0, description="ENVIRONMENT_CHANGE: visibility, m."
    )
    fog_density: float | None = Field(
        None, ge=0.0, le=1.0, description="ENVIRONMENT_CHANGE: fog density, [0, 1]."
    )
    precipitation_mm_h: float | None = Field(
        None, ge=0.0, le=500.0, description="ENVIRONMENT_CHANGE: rain rate, mm/h."
    )
    use_payload: bool = Field(False, description="Payload values win over the rule's.")
    description: str = Field("", description="What the rule means, for people.")

    @model_validator(mode="after")
    def _complete(self) -> Self:
        if self.command is CommandType.SET_THREAT and (self.level is None) == (self.shift is None):
            raise ValueError(f"rule for {self.event}: SET_THREAT needs exactly one of level, shift")
        if (
            self.command is CommandType.ENVIRONMENT_CHANGE
            and self.visibility_m is None
            and self.fog_density is None
            and self.precipitation_mm_h is None
        ):
            raise ValueError(
                f"rule for {self.event}: ENVIRONMENT_CHANGE needs visibility_m, fog_density or "
                "precipitation_mm_h"
            )
        return self


class TriggerRules(BaseModel):
    """A rule set, in file order."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    rules: tuple[TriggerRule, ...] = Field(description="Rules, applied in this order.")

    @classmethod
    def from_toml(cls, path: str | Path | None = None) -> TriggerRules:
        """Load ``[[rules]]`` from TOML; ``None`` loads the shipped default.

        Raises:
            ConfigError: the file is missing, not TOML, or a rule breaks a field rule.
        """
        p = Path(path) if path is not None else shipped_path(DEFAULT_RULES_FILE)
        return validate(cls, read_toml(p), str(p))


@dataclass
class EnvironmentConditions:
    """Environment state the triggers change and the kernel reads each tick."""

    visibility_m: float = DEFAULT_VISIBILITY_M
    fog_density: float = DEFAULT_FOG_DENSITY
    precipitation_mm_h: float = 0.0
    """Rain rate the events set, mm/h (it moves the soil's moisture in episodes with weather)."""


class TriggerRecord(BaseModel):
    """One applied (or refused) event in the trigger log."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    tick: int = Field(description="Tick the event was applied at.")
    event_tick: int = Field(description="Tick stamped on the event.")
    event_id: int = Field(description="Event id.")
    event_type: str = Field(description="Event type.")
    command: CommandType | None = Field(description="Command emitted; None when none was.")
    result: str = Field(description="APPLIED, UNKNOWN, DUPLICATE or FAILED.")
    detail: str = Field(description="What changed, in words.")


class TriggerManager:
    """Maps events to commands by rule and applies them.

    Args:
        rules: the rule set; ``None`` loads ``data/triggers.toml``.
        constraints: receives SET_THREAT and LOGISTICS_FRICTION; ``None`` makes a default one.
        environment: receives ENVIRONMENT_CHANGE; ``None`` starts clear (10 km, no fog).
    """

    def __init__(
        self,
        rules: TriggerRules | None = None,
        constraints: ConstraintManager | None = None,
        environment: EnvironmentConditions | None = None,
    ) -> None:
        self.rules = rules if rules is not None else TriggerRules.from_toml()
        self.constraints = constraints if constraints is not None else ConstraintManager()
        self.environment = environment if environment is not None else EnvironmentConditions()
        self._queue: list[tuple[int, int, int, Event]] = []
        self._seq = 0
        self._seen: set[int] = set()
        self._log: list[TriggerRecord] = []
        self.counts: Counter[str] = Counter()
        self.unknown_counts: Counter[str] = Counter()
        self._last_tick: int | None = None

    @classmethod
    def from_toml(
        cls, path: str | Path | None = None, constraints: ConstraintManager | None = None
    ) -> TriggerManager:
        """A manager over the rules in ``path`` (shipped default when ``None``)."""
        return cls(TriggerRules.from_toml(path), constraints)

    @property
    def threat_level(self) -> ThreatLevel:
        """The current threat level (held by the ConstraintManager)."""
        return self.constraints.threat_level

    @property
    def pending(self) -> int:
        """Events queued for a later tick."""
        return len(self._queue)

    @property
    def log(self) -> tuple[TriggerRecord, ...]:
        """Every applied, unknown, duplicate or failed event so far."""
        return tuple(self._log)

    def submit(self, events: Event | Iterable[Event]) -> None:
        """Queue events; they take effect in ``step`` at their stamped tick."""
        if isinstance(events, Event):
            events = (events,)
        for ev in events:
            self.counts["received"] += 1
            heapq.heappush(self._queue, (ev.tick, ev.event_id, self._seq, ev))
            self._seq += 1

    def step(self, tick: int) -> list[TriggerRecord]:
        """Apply every queued event stamped at or before ``tick``, in (tick, event_id) order.

        Returns:
            The records of this step.
        """
        start = len(self._log)
        while self._queue and self._queue[0][0] <= tick:
            _, _, _, ev = heapq.heappop(self._queue)
            self._apply_event(ev, tick)
        self._last_tick = tick
        return self._log[start:]

    def process(self, events: Iterable[Event], tick: int) -> list[TriggerRecord]:
        """``submit(events)`` then ``step(tick)``."""
        self.submit(events)
        return self.step(tick)

    def snapshot(self) -> dict[str, Any]:
        """Counters and environment for logs and reports (plain dict)."""
        return {
            "threat_level": self.threat_level.value,
            "visibility_m": self.environment.visibility_m,
            "fog_density": self.environment.fog_density,
            "precipitation_mm_h": self.environment.precipitation_mm_h,
            "counts": dict(self.counts),
            "unknown": dict(self.unknown_counts),
            "pending": self.pending,
        }

    # -- internals ------------------------------------------------------------------------

    def _record(
        self, tick: int, ev: Event, command: CommandType | None, result: str, detail: str
    ) -> None:
        self._log.append(
            TriggerRecord(
                tick=tick,
                event_tick=ev.tick,
                event_id=ev.event_id,
                event_type=ev.event_type,
                command=command,
                result=result,
                detail=detail,
            )
        )

    def _apply_event(self, ev: Event, tick: int) -> None:
        if ev.event_id in self._seen:
            self.counts["duplicate"] += 1
            self._record(tick, ev, None, "DUPLICATE", f"event_id {ev.event_id} seen before")
            return
        self._seen.add(ev.event_id)
        if self._last_tick is not None and ev.tick <= self._last_tick:
            # Its tick had already been stepped when it arrived: applied late, at this step.
            self.counts["late"] += 1
        matched = [
            r
            for r in self.rules.rules
            if r.event == ev.event_type and (r.topic is None or r.topic == ev.topic)
        ]
        if not matched:
            self.counts["unknown"] += 1
            self.unknown_counts[ev.event_type] += 1
            if self.unknown_counts[ev.event_type] == 1:
                log.warning("no rule for event type %s (event_id %d)", ev.event_type, ev.event_id)
            self._record(tick, ev, None, "UNKNOWN", f"no rule for {ev.event_type}")
            return
        for rule in matched:
            try:
                detail = self._apply_rule(rule, ev)
            except TestbedError as exc:
                self.counts["failed"] += 1
                log.warning("event_id %d: %s failed: %s", ev.event_id, rule.command.value, exc)
                self._record(tick, ev, rule.command, "FAILED", str(exc))
                continue
            self.counts["applied"] += 1
            self._record(tick, ev, rule.command, "APPLIED", detail)

    def _apply_rule(self, rule: TriggerRule, ev: Event) -> str:
        pl = ev.payload
        c = self.constraints
        if rule.command is CommandType.SET_THREAT:
            old = c.threat_level
            if rule.use_payload and pl.threat_level is not None:
                new = c.set_threat(pl.threat_level)
            elif rule.level is not None:
                new = c.set_threat(rule.level)
            else:
                new = c.shift_threat(rule.shift or 0)
            return f"threat {old.value} -> {new.value}"
        if rule.command is CommandType.LOGISTICS_FRICTION:
            if not rule.engage:
                c.release_friction()
                return "friction released"
            p = pl.interdiction_rate if rule.use_payload else None
            p = p if p is not None else rule.interdiction_p
            c.engage_friction(p)
            return f"friction engaged, interdiction p={c.interdiction_p:g}"
        env = self.environment
        vis = pl.visibility_m if rule.use_payload else None
        fog = pl.fog_density if rule.use_payload else None
        vis = vis if vis is not None else rule.visibility_m
        fog = fog if fog is not None else rule.fog_density
        if vis is not None:
            env.visibility_m = float(vis)
        if fog is not None:
            env.fog_density = float(fog)
        detail = f"visibility {env.visibility_m:g} m, fog {env.fog_density:g}"
        rain = pl.precipitation_mm_h if rule.use_payload else None
        rain = rain if rain is not None else rule.precipitation_mm_h
        if rain is not None and float(rain) != env.precipitation_mm_h:  # named when it changes
            env.precipitation_mm_h = float(rain)
            detail += f", rain {env.precipitation_mm_h:g} mm/h"
        return detail
