"""ZeroMQ event injection: a seeded event process, the EventInjector (PUB) and EventSubscriber.

Wire format: a two-frame message ``[topic, json]``; ``topic`` is the ASCII ``EventTopic`` name
(``ENVIRONMENT_UPDATE`` or ``THREAT_VECTOR``) and ``json`` an ``mjtestbed.icd.Event``.

Slow joiners. PUB/SUB drops whatever is published before a subscriber's subscription reaches
the publisher. We handle that three ways, and say which happened:

1. Readiness handshake. The injector's socket is an XPUB, which receives subscription frames.
   Every ``EventSubscriber`` subscribes to its topics and then to a unique ``READY/<id>`` topic
   (never published); ZeroMQ delivers the frames in order on one connection, so when the
   injector sees the READY frame, that subscriber's topic filters are in place and nothing sent
   afterwards is lost to it. ``EventInjector.wait_for_subscribers(n)`` blocks on that. A plain
   SUB socket (not our class) sends no READY frame: it gets the warm-up below instead.
2. Tick stamps. Events carry the tick they are for; ``TriggerManager`` applies them at that tick,
   so publishing a timeline early (``pace="burst"`` or ``lead_ticks``) changes nothing in the
   episode, and an event that comes after its tick is applied late and counted.
3. Gap accounting. The injector numbers events 0, 1, 2, ...; the subscriber counts ids it never
   saw (``stats["missed"]``), so a subscriber that joined late knows how much it missed.

Without a handshake (``wait_subscribers=0``) the injector sleeps ``warmup_s`` after binding, a
documented warm-up that usually but not certainly suffices; the gap count then tells the truth.
"""

from __future__ import annotations

import itertools
import logging
import os
import time
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any, Literal, Self

import numpy as np
import zmq
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from mjtestbed.enums import EventTopic, EventType
from mjtestbed.errors import ConfigError, IcdError
from mjtestbed.icd import Event, EventPayload, IcdParseError, format_validation_error, parse_event
from mjtestbed.logistics.shipped import shipped_path
from mjtestbed.runtime.tomlio import read_toml, validate

log = logging.getLogger(__name__)

DEFAULT_ENDPOINT = "tcp://127.0.0.1:5555"
DEFAULT_INJECT_FILE = "inject_random.toml"
READY_PREFIX = b"READY/"

TOPIC_OF: dict[str, EventTopic] = {
    EventType.THREAT_LEVEL_INCREASE: EventTopic.THREAT_VECTOR,
    EventType.THREAT_LEVEL_DECREASE: EventTopic.THREAT_VECTOR,
    EventType.POPUP_THREAT: EventTopic.THREAT_VECTOR,
    EventType.DEGRADED_INFRASTRUCTURE: EventTopic.ENVIRONMENT_UPDATE,
    EventType.WEATHER_DEGRADATION: EventTopic.ENVIRONMENT_UPDATE,
}
"""Topic each known event type is published on."""

_DEFAULT_MIX = {
    EventType.THREAT_LEVEL_INCREASE.value: 3.0,
    EventType.THREAT_LEVEL_DECREASE.value: 2.0,
    EventType.DEGRADED_INFRASTRUCTURE.value: 1.0,
    EventType.WEATHER_DEGRADATION.value: 2.0,
    EventType.POPUP_THREAT.value: 1.0,
}


# --------------------------------------------------------------------------- configuration


class RandomProcessConfig(BaseModel):
    """The seeded event process: Poisson arrivals per tick, a categorical mix of types."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    rate_hz: float = Field(
        0.1, ge=0.0, description="Mean events per simulated second (Poisson), 1/s."
    )
    mix: dict[str, float] = Field(
        default_factory=lambda: dict(_DEFAULT_MIX),
        description="Relative weight of each known EventType name (weights >= 0, sum > 0).",
    )
    visibility_m_range: tuple[float, float] = Field(
        (200.0, 3000.0), description="WEATHER_DEGRADATION visibility, uniform in [lo, hi], m."
    )
    fog_density_range: tuple[float, float] = Field(
        (0.2, 0.9), description="WEATHER_DEGRADATION fog density, uniform in [lo, hi]."
    )
    interdiction_rate: float | None = Field(
        None, ge=0.0, le=1.0, description="DEGRADED_INFRASTRUCTURE payload p (None: table's)."
    )
    area_m: tuple[float, float, float, float] | None = Field(
        None, description="POPUP_THREAT position box (x_min, y_min, x_max, y_max), ENU m."
    )
    radius_m_range: tuple[float, float] = Field(
        (50.0, 300.0), description="POPUP_THREAT radius of effect, uniform in [lo, hi], m."
    )

    @model_validator(mode="after")
    def _check(self) -> Self:
        for name in self.mix:
            if name not in TOPIC_OF:
                raise ValueError(f"mix key {name!r} is not one of {sorted(TOPIC_OF)}")
        if any(w < 0 for w in self.mix.values()) or sum(self.mix.values()) <= 0:
            raise ValueError(f"mix weights {self.mix} must be >= 0 with a positive sum")
        lo, hi = self.visibility_m_range
        if not 0 < lo <= hi:
            raise ValueError(f"visibility_m_range={self.visibility_m_range} needs 0 < lo <= hi")
        lo, hi = self.fog_density_range
        if not 0 <= lo <= hi <= 1:
            raise ValueError(f"fog_density_range={self.fog_density_range} needs 0<=lo<=hi<=1")
        lo, hi = self.radius_m_range
        if not 0 < lo <= hi:
            raise ValueError(f"radius_m_range={self.radius_m_range} needs 0 < lo <= hi")
        if self.area_m is not None:
            x0, y0, x1, y1 = self.area_m
            if not (x0 < x1 and y0 < y1):
                raise ValueError(f"area_m={self.area_m} needs x_min < x_max and y_min < y_max")
        return self


class TimelineEvent(BaseModel):
    """One scripted event."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    tick: int = Field(ge=0, description="Tick the event is for.")
    event_type: str = Field(description="Upper-snake event type.")
    topic: EventTopic | None = Field(
        None, description="Topic; derived from the type for known types, required otherwise."
    )
    payload: dict[str, Any] = Field(default_factory=dict, description="EventPayload fields.")


class InjectorConfig(BaseModel):
    """Everything ``mjtestbed inject`` needs (TOML: top keys, ``[random]``, ``[[events]]``)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    endpoint: str = Field(DEFAULT_ENDPOINT, description="Address the PUB socket binds.")
    scenario_id: str = Field("default", description="scenario_id stamped on every event.")
    seed: int = Field(0, ge=0, description="Root seed of the random process.")
    tick_hz: float = Field(10.0, gt=0.0, description="Kernel tick rate the stamps assume, Hz.")
    duration_s: float | None = Field(
        60.0, gt=0.0, description="Random mode: simulated span; timeline: cut-off (None: all)."
    )
    mode: Literal["random", "timeline"] | None = Field(
        None, description="Event source; default: timeline when [[events]] exist, else random."
    )
    random: RandomProcessConfig = Field(
        default_factory=RandomProcessConfig, description="The random process."
    )
    events: tuple[TimelineEvent, ...] = Field((), description="The scripted timeline.")
    pace: Literal["realtime", "burst"] = Field(
        "realtime", description="realtime: send each event at its tick time; burst: all at once."
    )
    lead_ticks: int = Field(0, ge=0, description="Realtime: send events this many ticks early.")
    wait_subscribers: int = Field(
        1, ge=0, description="Readiness handshake: wait for this many subscribers (0: warm-up)."
    )
    wait_timeout_s: float = Field(10.0, gt=0.0, description="Longest handshake wait, s.")
    warmup_s: float = Field(0.3, ge=0.0, description="Sleep after bind when not waiting, s.")

    @property
    def resolved_mode(self) -> Literal["random", "timeline"]:
        """The event source actually used."""
        if self.mode is not None:
            return self.mode
        return "timeline" if self.events else "random"

    @classmethod
    def from_toml(cls, path: str | Path | None = None) -> InjectorConfig:
        """Load from TOML; ``None`` loads the shipped ``data/inject_random.toml``.

        Raises:
            ConfigError: the file is missing, not TOML, or breaks a field rule.
        """
        p = Path(path) if path is not None else shipped_path(DEFAULT_INJECT_FILE)
        return validate(cls, read_toml(p), str(p))


# --------------------------------------------------------------------------- event sources


def _floats(payload: dict[str, Any]) -> dict[str, Any]:
    # TOML writes 150 for 150.0; the ICD's floats are strict, so widen integers here.
    def widen(v: Any) -> Any:
        if isinstance(v, int) and not isinstance(v, bool):
            return float(v)
        if isinstance(v, list | tuple):
            return tuple(widen(x) for x in v)
        return v

    return {k: widen(v) for k, v in payload.items()}


def _make_event(
    scenario_id: str,
    tick: int,
    tick_hz: float,
    event_id: int,
    topic: EventTopic,
    etype: str,
    payload: dict[str, Any],
) -> Event:
    try:
        return Event(
            scenario_id=scenario_id,
            tick=int(tick),
            sim_time_s=float(tick / tick_hz),
            event_id=int(event_id),
            topic=topic,
            event_type=etype,
            payload=EventPayload(**_floats(payload)),
        )
    except ValidationError as exc:
        raise ConfigError(
            f"event {event_id} ({etype} at tick {tick}): {format_validation_error(exc)}"
        ) from None


def random_events(
    config: RandomProcessConfig,
    *,
    n_ticks: int,
    tick_hz: float = 10.0,
    scenario_id: str = "default",
    rng: np.random.Generator | int | None = None,
) -> list[Event]:
    """Draw an event timeline from the random process.

    Each tick holds ``Poisson(rate_hz / tick_hz)`` events; each event's type follows ``mix`` and
    its payload the configured ranges. Ids run 0, 1, 2, ... in tick order.

    Args:
        config: the process.
        n_ticks: ticks to cover, [0, n_ticks).
        tick_hz: tick rate, Hz (converts rate_hz to a per-tick mean and ticks to sim_time_s).
        scenario_id: stamped on every event.
        rng: generator or seed (give it its own SeedSequence child).

    Returns:
        Events sorted by (tick, event_id).
    """
    gen = np.random.default_rng(rng)
    names = sorted(config.mix)
    weights = np.array([config.mix[n] for n in names], dtype=np.float64)
    weights /= weights.sum()
    counts = gen.poisson(config.rate_hz / tick_hz, size=n_ticks)
    out: list[Event] = []
    ids = itertools.count()
    for tick in np.flatnonzero(counts):
        for _ in range(int(counts[tick])):
            etype = names[int(gen.choice(len(names), p=weights))]
            payload: dict[str, Any] = {}
            if etype == EventType.WEATHER_DEGRADATION:
                payload["visibility_m"] = float(gen.uniform(*config.visibility_m_range))
                payload["fog_density"] = float(gen.uniform(*config.fog_density_range))
            elif etype == EventType.DEGRADED_INFRASTRUCTURE:
                if config.interdiction_rate is not None:
                    payload["interdiction_rate"] = float(config.interdiction_rate)
            elif etype == EventType.POPUP_THREAT:
                payload["radius_m"] = float(gen.uniform(*config.radius_m_range))
                if config.area_m is not None:
                    x0, y0, x1, y1 = config.area_m
                    payload["position_m"] = (float(gen.uniform(x0, x1)), float(gen.uniform(y0, y1)))
            out.append(
                _make_event(
                    scenario_id, int(tick), tick_hz, next(ids), TOPIC_OF[etype], etype, payload
                )
            )
    return out


def timeline_events(
    timeline: Sequence[TimelineEvent],
    *,
    tick_hz: float = 10.0,
    scenario_id: str = "default",
    max_tick: int | None = None,
) -> list[Event]:
    """Turn a scripted timeline into events sorted by tick (stable), ids 0, 1, 2, ...

    Raises:
        ConfigError: an unknown type without a topic, or a payload that breaks the ICD.
    """
    order = sorted(range(len(timeline)), key=lambda i: timeline[i].tick)
    out = []
    for i in order:
        te = timeline[i]
        if max_tick is not None and te.tick >= max_tick:
            continue
        topic = te.topic or TOPIC_OF.get(te.event_type)
        if topic is None:
            raise ConfigError(
                f"events[{i}].topic is required for event_type={te.event_type!r} "
                f"(known types: {sorted(TOPIC_OF)})"
            )
        out.append(
            _make_event(scenario_id, te.tick, tick_hz, len(out), topic, te.event_type, te.payload)
        )
    return out


def generate_events(
    config: InjectorConfig, rng: np.random.Generator | int | None = None
) -> list[Event]:
    """The events ``config`` describes (random draw seeded by ``rng``, default ``config.seed``).

    The same config and seed give the same list in any process, so a kernel may use this list
    in-process instead of a socket and get the same episode.
    """
    n_ticks = None if config.duration_s is None else round(config.duration_s * config.tick_hz)
    if config.resolved_mode == "timeline":
        return timeline_events(
            config.events, tick_hz=config.tick_hz, scenario_id=config.scenario_id, max_tick=n_ticks
        )
    if n_ticks is None:
        raise ConfigError("duration_s is required in random mode")
    return random_events(
        config.random,
        n_ticks=n_ticks,
        tick_hz=config.tick_hz,
        scenario_id=config.scenario_id,
        rng=config.seed if rng is None else rng,
    )


# --------------------------------------------------------------------------- publisher


class EventInjector:
    """ZeroMQ publisher of events (an XPUB socket bound at ``endpoint``).

    Args:
        endpoint: where to bind; ``tcp://127.0.0.1:*`` picks a free port (see ``endpoint``).
        context: a ZeroMQ context to share; ``None`` uses the process-wide instance.
        linger_ms: how long ``close`` waits to flush queued messages, ms.

    Raises:
        ConfigError: the endpoint cannot be bound.
    """

    def __init__(
        self,
        endpoint: str = DEFAULT_ENDPOINT,
        *,
        context: zmq.Context | None = None,
        linger_ms: int = 2000,
    ) -> None:
        self._ctx = context or zmq.Context.instance()
        self._sock = self._ctx.socket(zmq.XPUB)
        self._sock.setsockopt(zmq.XPUB_VERBOSE, 1)
        self._sock.setsockopt(zmq.SNDHWM, 100_000)
        self._sock.setsockopt(zmq.LINGER, linger_ms)
        try:
            self._sock.bind(endpoint)
        except zmq.ZMQError as exc:
            self._sock.close(0)
            raise ConfigError(f"endpoint={endpoint!r} cannot be bound: {exc}") from None
        self.endpoint: str = self._sock.getsockopt_string(zmq.LAST_ENDPOINT)
        """The bound address, with the real port when ``*`` was asked for."""
        self._ready: set[bytes] = set()
        self.plain_subscriptions = 0
        """Topic subscription frames seen (from any SUB socket, ours included)."""
        self.published = 0

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the socket (queued messages get ``linger_ms`` to leave)."""
        if not self._sock.closed:
            self._sock.close()

    @property
    def subscribers(self) -> int:
        """Connected subscribers whose READY handshake arrived (their filters are in place)."""
        return len(self._ready)

    def _drain_subscriptions(self, timeout_ms: int = 0) -> None:
        while self._sock.poll(timeout_ms, zmq.POLLIN):
            timeout_ms = 0
            frame = self._sock.recv()
            if not frame:
                continue
            topic = frame[1:]
            if frame[0] == 0:  # an unsubscription (a subscriber closed or left)
                self._ready.discard(topic)
                continue
            if topic.startswith(READY_PREFIX):
                if topic not in self._ready:
                    log.info("subscriber ready: %s", topic.decode("ascii", "replace"))
                self._ready.add(topic)
            else:
                self.plain_subscriptions += 1

    def wait_for_subscribers(self, count: int = 1, timeout_s: float = 10.0) -> int:
        """Block until ``count`` subscribers are ready or ``timeout_s`` passes.

        Returns:
            The subscribers seen (fewer than ``count`` means the wait timed out).
        """
        deadline = time.monotonic() + timeout_s
        self._drain_subscriptions()
        while self.subscribers < count:
            left = deadline - time.monotonic()
            if left <= 0:
                break
            self._drain_subscriptions(timeout_ms=max(1, int(min(left, 0.1) * 1000)))
        return self.subscribers

    def publish(self, event: Event) -> None:
        """Send one event as ``[topic, json]``."""
        self._sock.send_multipart([event.topic.value.encode("ascii"), event.to_json_bytes()])
        self.published += 1

    def publish_raw(self, frames: Sequence[bytes]) -> None:
        """Send arbitrary frames (for testing receivers against malformed messages)."""
        self._sock.send_multipart(list(frames))

    def run(
        self,
        events: Iterable[Event],
        *,
        tick_hz: float = 10.0,
        pace: Literal["realtime", "burst"] = "realtime",
        lead_ticks: int = 0,
        until_s: float | None = None,
        on_publish: Callable[[Event], None] | None = None,
    ) -> int:
        """Publish a timeline.

        Args:
            events: sorted by tick (as ``generate_events`` returns them).
            tick_hz: tick rate; realtime pacing sends tick ``k`` at ``(k - lead_ticks)/tick_hz``
                seconds after the call.
            pace: ``realtime`` or ``burst`` (everything now).
            lead_ticks: realtime: send each event this many ticks ahead of its stamp.
            until_s: keep running until this many seconds after the call (None: last event).
            on_publish: called after each event is sent.

        Returns:
            The number of events published.
        """
        t0 = time.monotonic()
        n = 0
        for ev in events:
            if pace == "realtime":
                due = t0 + max(0.0, (ev.tick - lead_ticks) / tick_hz)
                while (left := due - time.monotonic()) > 0:
                    self._drain_subscriptions(timeout_ms=max(1, int(min(left, 0.1) * 1000)))
            self.publish(ev)
            n += 1
            if on_publish is not None:
                on_publish(ev)
        if until_s is not None:
            while (left := t0 + until_s - time.monotonic()) > 0:
                self._drain_subscriptions(timeout_ms=max(1, int(min(left, 0.1) * 1000)))
        return n


# --------------------------------------------------------------------------- subscriber

_READY_IDS = itertools.count()


class EventSubscriber:
    """Non-blocking ZeroMQ subscriber for the kernel: call ``poll()`` once per tick.

    Malformed messages (wrong frame count, unknown topic, bad JSON, ICD violations, a topic
    frame that disagrees with the event) are counted in ``stats["malformed"]`` by reason, logged
    once per reason and dropped.

    Args:
        endpoint: the injector's address.
        topics: topics to subscribe to (default both).
        scenario_id: when given, events of another scenario are counted and dropped.
        context: a ZeroMQ context to share; ``None`` uses the process-wide instance.
    """

    def __init__(
        self,
        endpoint: str = DEFAULT_ENDPOINT,
        *,
        topics: Iterable[EventTopic | str] = tuple(EventTopic),
        scenario_id: str | None = None,
        context: zmq.Context | None = None,
    ) -> None:
        self._ctx = context or zmq.Context.instance()
        self._sock = self._ctx.socket(zmq.SUB)
        self._sock.setsockopt(zmq.RCVHWM, 100_000)
        self._sock.setsockopt(zmq.LINGER, 0)
        self.topics = tuple(EventTopic(t) for t in topics)
        for t in self.topics:
            self._sock.setsockopt(zmq.SUBSCRIBE, t.value.encode("ascii"))
        # Subscribed last: when the injector sees it, the topic filters above are in place.
        self.ready_topic = READY_PREFIX + f"{os.getpid()}-{next(_READY_IDS)}".encode()
        self._sock.setsockopt(zmq.SUBSCRIBE, self.ready_topic)
        try:
            self._sock.connect(endpoint)
        except zmq.ZMQError as exc:
            self._sock.close(0)
            raise ConfigError(f"endpoint={endpoint!r} cannot be connected: {exc}") from None
        self.endpoint = endpoint
        self.scenario_id = scenario_id
        self.stats: Counter[str] = Counter()
        self.malformed: Counter[str] = Counter()
        self._next_id: int | None = None

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the socket."""
        if not self._sock.closed:
            self._sock.close()

    def poll(self, max_messages: int | None = None) -> list[Event]:
        """Take every message waiting now, without blocking.

        Args:
            max_messages: stop after this many messages (None: drain the queue).

        Returns:
            The valid events received, in arrival order.
        """
        out: list[Event] = []
        for _ in itertools.count() if max_messages is None else range(max_messages):
            try:
                frames = self._sock.recv_multipart(zmq.NOBLOCK)
            except zmq.Again:
                break
            ev = self._decode(frames)
            if ev is not None:
                out.append(ev)
        return out

    def receive(self, count: int, timeout_s: float = 5.0) -> list[Event]:
        """Block until ``count`` valid events arrived or ``timeout_s`` passed (tools, tests)."""
        deadline = time.monotonic() + timeout_s
        out: list[Event] = []
        while len(out) < count:
            left = deadline - time.monotonic()
            if left <= 0 or not self._sock.poll(max(1, int(left * 1000)), zmq.POLLIN):
                break
            out.extend(self.poll(max_messages=count - len(out)))
        return out

    def _drop(self, reason: str, detail: str) -> None:
        self.malformed[reason] += 1
        self.stats["malformed"] += 1
        if self.malformed[reason] == 1:
            log.warning("dropped a malformed event message (%s): %s", reason, detail)

    def _decode(self, frames: list[bytes]) -> Event | None:
        self.stats["messages"] += 1
        if len(frames) != 2:
            self._drop("frame_count", f"{len(frames)} frames, expected [topic, json]")
            return None
        topic_raw, body = frames
        try:
            topic = EventTopic(topic_raw.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            self._drop("unknown_topic", f"topic frame {topic_raw[:40]!r}")
            return None
        try:
            ev = parse_event(body)
        except IcdParseError as exc:
            self._drop(str(exc.reason), str(exc))
            return None
        except IcdError as exc:  # pragma: no cover - parse_event raises IcdParseError
            self._drop("schema_invalid", str(exc))
            return None
        if ev.topic is not topic:
            self._drop("topic_mismatch", f"frame {topic.value} but event.topic {ev.topic.value}")
            return None
        if self.scenario_id is not None and ev.scenario_id != self.scenario_id:
            self.stats["wrong_scenario"] += 1
            return None
        self.stats["received"] += 1
        if self._next_id is None:
            self.stats["missed"] += ev.event_id  # joined late: ids 0 .. id-1 never arrived
        elif ev.event_id > self._next_id:
            self.stats["missed"] += ev.event_id - self._next_id
        if self._next_id is None or ev.event_id >= self._next_id:
            self._next_id = ev.event_id + 1
        return ev


def events_to_jsonl(events: Iterable[Event]) -> str:
    """Events as JSON lines (the ``mjtestbed inject --dry-run`` output)."""
    return "".join(ev.to_json() + "\n" for ev in events)


def events_from_jsonl(text: str) -> list[Event]:
    """Parse JSON lines written by ``events_to_jsonl``."""
    return [parse_event(line) for line in text.splitlines() if line.strip()]


__all__ = [
    "DEFAULT_ENDPOINT",
    "TOPIC_OF",
    "EventInjector",
    "EventSubscriber",
    "InjectorConfig",
    "RandomProcessConfig",
    "TimelineEvent",
    "events_from_jsonl",
    "events_to_jsonl",
    "generate_events",
    "random_events",
    "timeline_events",
]
