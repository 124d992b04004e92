"""DIS (IEEE 1278.1) bridge: our vehicles out as Entity State PDUs, the exercise's entities and
detonations in.

Out (:class:`EntityStateSender`): every vehicle of each manifest is considered; a PDU is sent
on the DIS rules, not every tick: the first time, when the appearance changes, when the
heartbeat (default 5 s of simulated time) has passed, or when the dead-reckoned state the
receivers hold (DRM(F, P, W): last position + last velocity × elapsed time, attitude held)
is off by more than the position (1 m) or orientation (3°) threshold. ``stats`` counts what
was sent per reason and what the thresholds saved.

In (:class:`DisReceiver`, :class:`ForeignEntities`): Entity State PDUs of the exercise become
read-only ``FOREIGN_ENTITY`` entities, dead-reckoned with their own algorithm between PDUs and
dropped after a timeout (default 12 s, DIS's 2.4 heartbeats) or when their appearance says
deactivated; Detonation PDUs within a radius of one of our vehicles become ``POPUP_THREAT``
events for the TriggerManager. Every datagram or PDU that cannot be used is counted by reason
(:class:`~mjtestbed.transport.dis_pdu.DisDropReason`, plus ``other_exercise`` and ``own``) and
dropped; nothing raises into the session.

:class:`DisBridge` puts the two together for a session: ``events`` (the kernel's event source),
``publish`` (after each tick) and ``augment`` (the manifest listeners get).
"""

from __future__ import annotations

import logging
import math
import socket
import time
import tomllib
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError
from scipy.spatial.transform import Rotation

from mjtestbed.enums import EventTopic, EventType, OperationalStatus
from mjtestbed.errors import ConfigError, IcdError
from mjtestbed.icd import (
    EntityKind,
    EntityState,
    Event,
    EventPayload,
    GeoOrigin,
    ScenarioManifest,
    format_validation_error,
)
from mjtestbed.terrain.geo import GeoReference
from mjtestbed.transport.dis_pdu import (
    APPEARANCE_DAMAGE_SHIFT,
    APPEARANCE_DEACTIVATED,
    APPEARANCE_MOBILITY_KILL,
    PDU_TYPE_NAMES,
    DetonationRecord,
    DisDropReason,
    DisEntityType,
    DisParseError,
    EntityStateRecord,
    decode_pdu,
    dis_euler_from_matrix,
    dis_timestamp,
    encode_entity_state,
    matrices_from_dis_euler,
    matrix_to_quat,
    quat_to_matrix,
    split_datagram,
)
from mjtestbed.transport.udp import parse_target

__all__ = [
    "DEFAULT_ENTITY_TYPES",
    "DIS_PORT",
    "EVENT_ID_BASE",
    "DisBridge",
    "DisReceiver",
    "DisSettings",
    "EntityStateSender",
    "ForeignEntities",
    "ForeignEntity",
    "ReceiverCounts",
    "SenderStats",
    "load_dis_settings",
]

log = logging.getLogger(__name__)

DIS_PORT = 3000
"""The customary DIS UDP port (it is also our manifest port: give DIS another one on one host)."""

EVENT_ID_BASE = 2**52
"""Events made from Detonation PDUs are numbered from here (injectors number from 0)."""

DEFAULT_ENTITY_TYPES: Mapping[str, DisEntityType] = {
    EntityKind.TRACKED_VEHICLE.value: DisEntityType(category=9),  # large tracked utility vehicle
    EntityKind.WHEELED_VEHICLE.value: DisEntityType(category=7),  # large wheeled utility vehicle
    EntityKind.SUPPLY_DEPOT.value: DisEntityType(kind=5, category=0),  # cultural feature, land
}
"""SISO-REF-010 types by entity kind: platform (1), land (1), United States (225), category; a
supply depot (a resupply-as-physics episode's) is a land cultural feature (5), category other."""

TANKER_ENTITY_TYPE = DisEntityType(category=7, subcategory=19)
"""A supply vehicle (a fleet unit with ``role = "tanker"``): SISO-REF-010 1.1.225.7.19, a large
wheeled utility vehicle of the Oshkosh HEMTT 8x8 family, whose fuel servicing truck is the
M978 (specific 0: the family)."""

VEHICLE_KINDS = frozenset({EntityKind.TRACKED_VEHICLE, EntityKind.WHEELED_VEHICLE})
"""Our vehicles: a detonation near one of them raises a threat."""
SENT_KINDS = VEHICLE_KINDS | {EntityKind.SUPPLY_DEPOT}
"""What we send Entity State PDUs of: the vehicles and the supply depots."""
_MAX_DATAGRAM = 65_535
_DRM_ROTATING = frozenset({3, 4, 7, 8})
_DRM_ACCELERATING = frozenset({4, 5, 8, 9})
_DRM_BODY = frozenset({6, 7, 8, 9})
_DIS_TO_BODY = np.array([1.0, -1.0, -1.0])  # DIS body (x fwd, y right, z down) -> ours


class DisSettings(BaseModel):
    """Identity and rules of the DIS bridge (``mjtestbed sil --dis-*``)."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    exercise: int = Field(1, ge=1, le=255, description="DIS exercise id; other exercises ignored.")
    site: int = Field(1, ge=1, le=65534, description="Site id of our entities.")
    application: int = Field(1, ge=1, le=65534, description="Application id of our entities.")
    force_id: int = Field(1, ge=0, le=255, description="Force id (1 friendly, 2 opposing, ...).")
    heartbeat_s: float = Field(
        5.0, gt=0, le=3600, description="Send an Entity State PDU at least this often, s."
    )
    position_threshold_m: float = Field(
        1.0, gt=0, description="Send when the dead-reckoned position is off by more, m."
    )
    orientation_threshold_deg: float = Field(
        3.0, gt=0, lt=180, description="Send when the held attitude is off by more, deg."
    )
    foreign_timeout_s: float = Field(
        12.0, gt=0, description="Drop a foreign entity not heard from for this long, s."
    )
    detonation_radius_m: float = Field(
        100.0,
        gt=0,
        description="A detonation this near one of our vehicles raises a threat, m.",
    )
    max_foreign: int = Field(
        64, ge=0, le=4000, description="Most foreign entities put in one manifest (by id order)."
    )
    entity_types: dict[str, DisEntityType] = Field(
        default_factory=dict,
        description="Entity type by entity id or by entity kind (ids win); defaults by kind.",
    )

    def with_tankers(self, tanker_ids: Iterable[str]) -> DisSettings:
        """These settings with :data:`TANKER_ENTITY_TYPE` for each of ``tanker_ids`` that has
        no ``entity_types`` entry of its own id (a type by id wins, as it does over kinds)."""
        extra = {t: TANKER_ENTITY_TYPE for t in tanker_ids if t not in self.entity_types}
        if not extra:
            return self
        return self.model_copy(update={"entity_types": {**self.entity_types, **extra}})

    def entity_type(self, entity_id: str, kind: str) -> DisEntityType:
        """The DIS entity type of one of our entities."""
        found = self.entity_types.get(entity_id) or self.entity_types.get(kind)
        return found or DEFAULT_ENTITY_TYPES.get(kind, DisEntityType(category=0))


_FLAG_NAMES = {
    "exercise": "--dis-exercise",
    "site": "--dis-site",
    "application": "--dis-app",
}


def load_dis_settings(path: str | Path | None = None, **overrides: Any) -> DisSettings:
    """DisSettings from a TOML file (its top-level keys are the fields), then ``overrides``.

    ``None`` overrides are ignored (a CLI flag that was not given).

    Raises:
        ConfigError: an unreadable file or an invalid field, naming it (or its CLI flag).
    """
    data: dict[str, Any] = {}
    source = "DIS settings"
    if path is not None:
        p = Path(path)
        source = str(p)
        if not p.is_file():
            raise ConfigError(f"DIS settings file {p} does not exist")
        try:
            data = tomllib.loads(p.read_text(encoding="utf-8"))
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise ConfigError(f"DIS settings file {p} is not valid TOML: {exc}") from None
    data.update({k: v for k, v in overrides.items() if v is not None})
    try:
        return DisSettings.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(f"{source}: {format_validation_error(exc, names=_FLAG_NAMES)}") from None


def _quat_angle_deg(q1: Sequence[float], q2: Sequence[float]) -> float:
    """Rotation angle between two attitudes (the ICD allows |q| within 1e-3 of 1: normalised)."""
    dot = abs(sum(a * b for a, b in zip(q1, q2, strict=True)))
    dot /= math.hypot(*q1) * math.hypot(*q2)
    return math.degrees(2.0 * math.acos(min(1.0, dot)))


def _appearance(status: OperationalStatus) -> int:
    if status is OperationalStatus.DISABLED:  # out of fuel: mobility kill, slight damage
        return APPEARANCE_MOBILITY_KILL | (1 << APPEARANCE_DAMAGE_SHIFT)
    return 0


def _open_socket(target: tuple[str, int] | None = None) -> socket.socket:
    fam = socket.AF_INET6 if target is not None and ":" in target[0] else socket.AF_INET
    sock = socket.socket(fam, socket.SOCK_DGRAM)
    if fam == socket.AF_INET:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_BROADCAST, 1)  # DIS is often broadcast
    sock.setblocking(False)
    return sock


# ============================================================================== outgoing
@dataclass
class SenderStats:
    """What the sender considered and sent; ``saved`` is what the DIS rules did not send."""

    entity_ticks: int = 0
    pdus_sent: int = 0
    bytes_sent: int = 0
    send_errors: int = 0
    by_reason: Counter[str] = field(default_factory=Counter)

    @property
    def saved(self) -> int:
        """Entity-ticks that sent nothing (a PDU every tick would have sent these)."""
        return self.entity_ticks - sum(v for k, v in self.by_reason.items() if k != "deactivate")

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready counters, with the share of entity-ticks the thresholds saved."""
        return {
            "entity_ticks": self.entity_ticks,
            "pdus_sent": self.pdus_sent,
            "bytes_sent": self.bytes_sent,
            "send_errors": self.send_errors,
            "by_reason": dict(sorted(self.by_reason.items())),
            "saved": self.saved,
            "saved_share": round(self.saved / self.entity_ticks, 4) if self.entity_ticks else 0.0,
        }


@dataclass
class _Sent:
    number: int
    t_s: float
    position_m: tuple[float, float, float]
    velocity_mps: tuple[float, float, float]
    quat_wxyz: tuple[float, float, float, float]
    appearance: int
    state: EntityState


class EntityStateSender:
    """Entity State PDUs for our vehicles, sent on the DIS heartbeat and thresholds.

    Args:
        settings: identity, thresholds and entity types.
        geo: the map's georeference.
        targets: ``host:port`` destinations (broadcast addresses work); None sends nothing
            but still decides and counts (for measuring what the thresholds save).
    """

    def __init__(
        self,
        settings: DisSettings,
        geo: GeoReference,
        targets: Iterable[str | tuple[str, int]] | None = None,
    ) -> None:
        self.settings = settings
        self.geo = geo
        self.targets = [parse_target(t) for t in (targets or ())]
        self._socks: dict[bool, socket.socket] = {}  # one socket per family (IPv6 or not)
        for t in self.targets:
            if (":" in t[0]) not in self._socks:
                self._socks[":" in t[0]] = _open_socket(t)
        self.stats = SenderStats()
        self._sent: dict[str, _Sent] = {}
        self._numbers: dict[str, int] = {}
        self._logged_error = False

    def entity_number(self, entity_id: str) -> int:
        """Our DIS entity number of an entity id (1, 2, ... in order of first appearance)."""
        n = self._numbers.get(entity_id)
        if n is None:
            n = len(self._numbers) + 1
            if n > 65534:
                raise ValueError("more than 65,534 entities: DIS entity numbers are exhausted")
            self._numbers[entity_id] = n
        return n

    def _reason(self, e: EntityState, t: float, appearance: int) -> str | None:
        last = self._sent.get(e.id)
        s = self.settings
        if last is None:
            return "first"
        if appearance != last.appearance:
            return "appearance"
        if t - last.t_s >= s.heartbeat_s - 1e-9:
            return "heartbeat"
        dt = t - last.t_s
        p = e.position_m
        pred = [last.position_m[i] + last.velocity_mps[i] * dt for i in range(3)]
        if math.dist(p, pred) > s.position_threshold_m:
            return "position"
        if _quat_angle_deg(e.quat_wxyz, last.quat_wxyz) > s.orientation_threshold_deg:
            return "orientation"
        return None

    def update(self, manifest: ScenarioManifest) -> int:
        """Consider every vehicle and depot of ``manifest``; send the PDUs due. Returns how many."""
        t = float(manifest.sim_time_s)
        due: list[tuple[EntityState, str, int]] = []
        for e in manifest.entities:
            if e.kind not in SENT_KINDS:
                continue
            self.stats.entity_ticks += 1
            appearance = _appearance(e.status)
            reason = self._reason(e, t, appearance)
            if reason is not None:
                due.append((e, reason, appearance))
        if due:
            self._send([(e, a) for e, _, a in due], t)
            self.stats.by_reason.update(reason for _, reason, _ in due)
        return len(due)

    def deactivate(self, sim_time_s: float) -> int:
        """Tell the exercise our entities left (appearance state deactivated). Returns PDUs."""
        items = [(s.state, s.appearance | APPEARANCE_DEACTIVATED) for s in self._sent.values()]
        if items:
            self._send(items, float(sim_time_s))
            self.stats.by_reason["deactivate"] += len(items)
        return len(items)

    def encode(self, states: Sequence[tuple[EntityState, int]], sim_time_s: float) -> list[bytes]:
        """The Entity State PDUs of ``(entity, appearance)`` pairs at ``sim_time_s``."""
        geo, s = self.geo, self.settings
        pos = np.array([e.position_m for e, _ in states], dtype=np.float64)
        vel = np.array([e.velocity_mps for e, _ in states], dtype=np.float64)
        ecef = geo.world_to_ecef(pos)
        jac = geo.jacobian(pos)
        u, _, vt = np.linalg.svd(jac)
        rot = u @ vt  # world -> ECEF rotation at each entity
        v_ecef = np.einsum("nij,nj->ni", jac, vel)
        body_to_ecef = rot @ quat_to_matrix(np.array([e.quat_wxyz for e, _ in states]))
        stamp = dis_timestamp(sim_time_s)
        out = []
        for i, (e, appearance) in enumerate(states):
            euler = dis_euler_from_matrix(body_to_ecef[i])
            out.append(
                encode_entity_state(
                    exercise=s.exercise,
                    site=s.site,
                    application=s.application,
                    entity=self.entity_number(e.id),
                    force_id=s.force_id,
                    entity_type=s.entity_type(e.id, e.kind.value),
                    location_ecef_m=ecef[i],
                    velocity_ecef_mps=v_ecef[i],
                    euler_rad=euler,
                    appearance=appearance,
                    marking=e.id,
                    timestamp=stamp,
                )
            )
        return out

    def _send(self, states: Sequence[tuple[EntityState, int]], t: float) -> None:
        pdus = self.encode(states, t)
        for (e, appearance), pdu in zip(states, pdus, strict=True):
            self._sent[e.id] = _Sent(
                self.entity_number(e.id),
                t,
                tuple(e.position_m),
                tuple(e.velocity_mps),
                tuple(e.quat_wxyz),
                appearance & ~APPEARANCE_DEACTIVATED,
                e,
            )
            self.stats.pdus_sent += 1
            for target in self.targets:
                try:
                    self._socks[":" in target[0]].sendto(pdu, target)
                except OSError as exc:
                    self.stats.send_errors += 1
                    if not self._logged_error:
                        log.warning("DIS send to %s:%s failed: %s (logged once)", *target, exc)
                        self._logged_error = True
                    continue
                self.stats.bytes_sent += len(pdu)

    def close(self) -> None:
        """Close the sockets."""
        for sock in self._socks.values():
            sock.close()
        self._socks.clear()


# ============================================================================== incoming
@dataclass
class ReceiverCounts:
    """What a DIS receiver heard: datagrams, PDUs by type, and drops by reason."""

    datagrams: int = 0
    pdus: Counter[str] = field(default_factory=Counter)
    dropped: Counter[str] = field(default_factory=Counter)
    unsupported: Counter[str] = field(default_factory=Counter)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready counters."""
        return {
            "datagrams": self.datagrams,
            "pdus": dict(sorted(self.pdus.items())),
            "dropped": dict(sorted(self.dropped.items())),
            "unsupported": dict(sorted(self.unsupported.items())),
        }


class DisReceiver:
    """Receives DIS datagrams on UDP; ``poll`` returns the usable PDUs of one exercise.

    Args:
        host: bind address (loopback unless the user asks otherwise).
        port: bind port (0 = ephemeral; see ``address``).
        exercise: keep PDUs of this exercise only (None keeps every exercise).
        own: ``(site, application)`` of our own entities, ignored when heard back.
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = DIS_PORT,
        *,
        exercise: int | None = None,
        own: tuple[int, int] | None = None,
    ) -> None:
        self.sock = _open_socket((host, port))
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self.sock.bind((host, port))
        except OSError as exc:
            self.sock.close()
            raise IcdError(f"cannot receive DIS on UDP {host}:{port}: {exc.strerror}") from None
        self.address: tuple[str, int] = self.sock.getsockname()[:2]
        self.exercise = exercise
        self.own = own
        self.counts = ReceiverCounts()
        self._logged: set[str] = set()

    def _drop(self, reason: str, detail: str) -> None:
        self.counts.dropped[reason] += 1
        if reason not in self._logged:
            self._logged.add(reason)
            log.warning("DIS PDU dropped (%s): %s (logged once per reason)", reason, detail)

    def feed(self, data: bytes) -> list[EntityStateRecord | DetonationRecord]:
        """Decode one datagram (what ``poll`` does per datagram; for tests and replays)."""
        self.counts.datagrams += 1
        try:
            pdus = split_datagram(data)
        except DisParseError as exc:
            self._drop(exc.reason.value, str(exc))
            return []
        out: list[EntityStateRecord | DetonationRecord] = []
        for raw in pdus:
            try:
                rec = decode_pdu(raw)
            except DisParseError as exc:
                if exc.reason is DisDropReason.UNSUPPORTED and exc.pdu_type is not None:
                    name = PDU_TYPE_NAMES.get(exc.pdu_type, f"type_{exc.pdu_type}")
                    self.counts.unsupported[name] += 1
                self._drop(exc.reason.value, str(exc))
                continue
            kind = "entity_state" if isinstance(rec, EntityStateRecord) else "detonation"
            self.counts.pdus[kind] += 1
            if self.exercise is not None and rec.exercise != self.exercise:
                self._drop("other_exercise", f"exercise {rec.exercise}, ours {self.exercise}")
                continue
            if (
                isinstance(rec, EntityStateRecord)
                and self.own is not None
                and (rec.site, rec.application) == self.own
            ):
                self.counts.dropped["own"] += 1  # our own PDUs heard back (broadcast)
                continue
            out.append(rec)
        return out

    def poll(self, max_datagrams: int = 10_000) -> list[EntityStateRecord | DetonationRecord]:
        """Drain the socket without blocking; the usable PDUs in arrival order."""
        out: list[EntityStateRecord | DetonationRecord] = []
        for _ in range(max_datagrams):
            try:
                data = self.sock.recv(_MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as exc:  # e.g. ICMP port unreachable reported on this socket
                self._drop("socket_error", str(exc))
                continue
            out.extend(self.feed(data))
        return out

    def wait(self, timeout_s: float) -> None:
        """Block until a datagram is readable or ``timeout_s`` passes."""
        import select

        select.select([self.sock], [], [], max(0.0, timeout_s))

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()


@dataclass
class ForeignEntity:
    """An entity of the exercise, as last heard, in world coordinates."""

    key: tuple[int, int, int]
    marking: str
    entity_type: tuple[int, int, int, int, int, int, int]
    force_id: int
    appearance: int
    dr_algorithm: int
    position_m: np.ndarray
    velocity_mps: np.ndarray
    acceleration_mps2: np.ndarray
    quat_wxyz: np.ndarray
    angular_velocity_rps: np.ndarray  # body rates, our body axes
    heard_s: float
    updates: int = 1

    @property
    def id(self) -> str:
        """Manifest id: ``dis-<site>-<application>-<entity>``."""
        return "dis-{}-{}-{}".format(*self.key)

    def at(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Dead-reckoned ``(position, velocity, quat_wxyz)`` at time ``t_s`` (its algorithm)."""
        dt = max(0.0, t_s - self.heard_s)
        alg = self.dr_algorithm
        if alg <= 1 or alg > 9:  # other / static / unknown: hold
            return self.position_m, np.zeros(3), self.quat_wxyz
        p = self.position_m + self.velocity_mps * dt
        v = self.velocity_mps
        if alg in _DRM_ACCELERATING:
            p = p + 0.5 * self.acceleration_mps2 * dt * dt
            v = v + self.acceleration_mps2 * dt
        q = self.quat_wxyz
        if alg in _DRM_ROTATING and np.any(self.angular_velocity_rps):
            w, x, y, z = q
            r = Rotation.from_quat([x, y, z, w]) * Rotation.from_rotvec(
                self.angular_velocity_rps * dt
            )
            qx, qy, qz, qw = r.as_quat()
            q = np.array([qw, qx, qy, qz])
        return p, v, q


class ForeignEntities:
    """The exercise's entities, kept from their Entity State PDUs and dead-reckoned.

    Args:
        geo: the map's georeference (ECEF -> world).
        timeout_s: drop an entity not heard from for this long.
    """

    def __init__(self, geo: GeoReference, timeout_s: float = 12.0) -> None:
        self.geo = geo
        self.timeout_s = float(timeout_s)
        self.entities: dict[tuple[int, int, int], ForeignEntity] = {}
        self.counts: Counter[str] = Counter()

    def apply(self, rec: EntityStateRecord, now_s: float) -> str:
        """Take one Entity State PDU; returns ``new``, ``update``, ``removed`` or ``ignored``."""
        return self.apply_many([rec], now_s)[0]

    def apply_many(self, records: Sequence[EntityStateRecord], now_s: float) -> list[str]:
        """Take Entity State PDUs in arrival order (converted in one vectorised pass)."""
        results = ["ignored"] * len(records)
        live = [i for i, r in enumerate(records) if not r.appearance & APPEARANCE_DEACTIVATED]
        if live:
            geo = self.geo
            recs = [records[i] for i in live]
            p = geo.ecef_to_world(np.array([r.location_ecef_m for r in recs]))
            jac = geo.jacobian(p)
            u, _, vt = np.linalg.svd(jac)
            world_to_ecef = u @ vt
            body_to_ecef = matrices_from_dis_euler(np.array([r.euler_rad for r in recs]))
            quats = matrix_to_quat(np.swapaxes(world_to_ecef, -1, -2) @ body_to_ecef)
            v_ecef = np.array([r.velocity_ecef_mps for r in recs], dtype=np.float64)
            a_ecef = np.array([r.acceleration_mps2 for r in recs], dtype=np.float64)
            body = np.array([r.dr_algorithm in _DRM_BODY for r in recs])
            if body.any():  # velocity and acceleration in DIS body axes
                v_ecef[body] = np.einsum(
                    "nij,nj->ni", body_to_ecef[body], _DIS_TO_BODY * v_ecef[body]
                )
                a_ecef[body] = np.einsum(
                    "nij,nj->ni", body_to_ecef[body], _DIS_TO_BODY * a_ecef[body]
                )
            v = np.linalg.solve(jac, v_ecef[..., None])[..., 0]
            a = np.linalg.solve(jac, a_ecef[..., None])[..., 0]
        by_index = {i: j for j, i in enumerate(live)}
        for i, rec in enumerate(records):
            key = (rec.site, rec.application, rec.entity)
            old = self.entities.get(key)
            j = by_index.get(i)
            if j is None:
                self.counts["deactivated"] += 1
                if self.entities.pop(key, None) is not None:
                    results[i] = "removed"
                continue
            self.entities[key] = ForeignEntity(
                key=key,
                marking=rec.marking,
                entity_type=rec.entity_type,
                force_id=rec.force_id,
                appearance=rec.appearance,
                dr_algorithm=rec.dr_algorithm,
                position_m=p[j],
                velocity_mps=v[j],
                acceleration_mps2=a[j],
                quat_wxyz=quats[j],
                angular_velocity_rps=_DIS_TO_BODY * np.array(rec.angular_velocity_rps),
                heard_s=float(now_s),
                updates=1 if old is None else old.updates + 1,
            )
            self.counts["new" if old is None else "updates"] += 1
            results[i] = "new" if old is None else "update"
        return results

    def expire(self, now_s: float) -> list[str]:
        """Drop the entities not heard from within the timeout; their ids."""
        gone = [k for k, e in self.entities.items() if now_s - e.heard_s > self.timeout_s]
        for k in gone:
            del self.entities[k]
        self.counts["timed_out"] += len(gone)
        return ["dis-{}-{}-{}".format(*k) for k in gone]

    def states(
        self, now_s: float, bounds: Any | None = None, limit: int | None = None
    ) -> list[EntityState]:
        """Manifest entities at ``now_s`` (dead-reckoned), inside ``bounds``, in id order."""
        self.counts["outside_map_now"] = 0
        if not self.entities:
            return []
        keys = sorted(self.entities)
        moved = [self.entities[k].at(now_s) for k in keys]
        p = np.array([m[0] for m in moved])
        v = np.array([m[1] for m in moved])
        q = np.array([m[2] for m in moved])
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        ok = np.isfinite(p).all(axis=1) & np.isfinite(v).all(axis=1) & np.isfinite(q).all(axis=1)
        if bounds is not None:
            inside = (
                (bounds.x_min_m <= p[:, 0])
                & (p[:, 0] <= bounds.x_max_m)
                & (bounds.y_min_m <= p[:, 1])
                & (p[:, 1] <= bounds.y_max_m)
                & (bounds.z_min_m <= p[:, 2])
                & (p[:, 2] <= bounds.z_max_m)
            )
            self.counts["outside_map_now"] = int(np.count_nonzero(ok & ~inside))
            ok &= inside
        # heading: the body x axis, clockwise from north (y)
        w, x, y, z = q.T
        heading = np.degrees(np.arctan2(2 * (x * y + w * z), 1 - 2 * (y * y + z * z)))
        heading = (90.0 - heading) % 360.0 % 360.0
        speed = np.linalg.norm(v, axis=1)
        out = []
        for i in np.flatnonzero(ok)[:limit]:
            fe = self.entities[keys[i]]
            damaged = (fe.appearance >> APPEARANCE_DAMAGE_SHIFT) & 3 == 3
            killed = bool(fe.appearance & APPEARANCE_MOBILITY_KILL) or damaged
            out.append(
                EntityState(
                    id=fe.id,
                    kind=EntityKind.FOREIGN_ENTITY,
                    position_m=tuple(p[i].tolist()),
                    quat_wxyz=tuple(q[i].tolist()),
                    velocity_mps=tuple(v[i].tolist()),
                    status=OperationalStatus.DISABLED if killed else OperationalStatus.NOMINAL,
                    speed_mps=float(speed[i]),
                    heading_deg=float(heading[i]) if heading[i] < 360.0 else 0.0,
                )
            )
        return out


# ============================================================================== the bridge
class DisBridge:
    """DIS for a session: PDUs out from the manifests, foreign entities and threats in.

    Args:
        settings: identity and rules.
        geo: the map's georeference.
        send_to: ``host:port`` targets of our Entity State PDUs (None: send none).
        listen: ``host:port`` to receive the exercise's PDUs on (None: receive none).
        clock: monotonic seconds, for dead reckoning and timeouts of foreign entities.
    """

    def __init__(
        self,
        settings: DisSettings,
        geo: GeoReference,
        *,
        send_to: Iterable[str | tuple[str, int]] | None = None,
        listen: str | tuple[str, int] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.settings = settings
        self.geo = geo
        self.clock = clock
        self.sender = EntityStateSender(settings, geo, send_to) if send_to else None
        self.receiver = None
        if listen is not None:
            host, port = parse_target(listen)
            self.receiver = DisReceiver(
                host, port, exercise=settings.exercise, own=(settings.site, settings.application)
            )
        self.foreign = ForeignEntities(geo, settings.foreign_timeout_s)
        self.detonations: Counter[str] = Counter()
        self._events = 0
        self._vehicles: dict[str, np.ndarray] = {}
        self._last_time_s = 0.0
        self.origin = GeoOrigin(
            lat_deg=geo.origin_lat_deg, lon_deg=geo.origin_lon_deg, alt_m=geo.alt_m, crs=geo.crs
        )

    def events(self, tick: int, scenario_id: str = "dis", sim_time_s: float = 0.0) -> list[Event]:
        """Take what arrived: update foreign entities; detonations near a vehicle -> events."""
        if self.receiver is None:
            return []
        now = self.clock()
        out = []
        states: list[EntityStateRecord] = []
        for rec in self.receiver.poll():
            if isinstance(rec, EntityStateRecord):
                states.append(rec)
                continue
            ev = self.detonation_event(rec, tick, scenario_id, sim_time_s)
            if ev is not None:
                out.append(ev)
        if states:
            self.foreign.apply_many(states, now)
        self.foreign.expire(now)
        return out

    def detonation_event(
        self, rec: DetonationRecord, tick: int, scenario_id: str, sim_time_s: float
    ) -> Event | None:
        """A ``POPUP_THREAT`` event when ``rec`` is within the radius of one of our vehicles."""
        self.detonations["received"] += 1
        if not self._vehicles:
            self.detonations["no_vehicle"] += 1
            return None
        p = self.geo.ecef_to_world(np.array(rec.location_ecef_m))
        ids = list(self._vehicles)
        d = np.linalg.norm(np.array([self._vehicles[i] for i in ids]) - p, axis=1)
        k = int(np.argmin(d))
        if d[k] > self.settings.detonation_radius_m:
            self.detonations["far"] += 1
            return None
        self.detonations["threat"] += 1
        self._events += 1
        return Event(
            scenario_id=scenario_id,
            tick=int(tick),
            sim_time_s=float(sim_time_s),
            event_id=EVENT_ID_BASE + self._events,
            topic=EventTopic.THREAT_VECTOR,
            event_type=EventType.POPUP_THREAT,
            payload=EventPayload(
                position_m=(float(p[0]), float(p[1])),
                radius_m=float(self.settings.detonation_radius_m),
                note=f"DIS detonation by {rec.firing[0]}:{rec.firing[1]}:{rec.firing[2]} "
                f"{d[k]:.1f} m from {ids[k]}",
            ),
        )

    def publish(self, manifest: ScenarioManifest) -> int:
        """After a tick: remember our vehicles, send the Entity State PDUs due. Returns PDUs."""
        self._vehicles = {
            e.id: np.array(e.position_m) for e in manifest.entities if e.kind in VEHICLE_KINDS
        }
        self._last_time_s = float(manifest.sim_time_s)
        return self.sender.update(manifest) if self.sender is not None else 0

    def augment(self, manifest: ScenarioManifest) -> ScenarioManifest:
        """``manifest`` with the georeference and the foreign entities now (dead-reckoned)."""
        foreign = self.foreign.states(
            self.clock(), manifest.world_bounds, limit=self.settings.max_foreign
        )
        return manifest.model_copy(
            update={"geo_origin": self.origin, "entities": (*manifest.entities, *foreign)}
        )

    def stats(self) -> dict[str, Any]:
        """JSON-ready counters of both directions."""
        return {
            "sent": self.sender.stats.as_dict() if self.sender is not None else None,
            "received": self.receiver.counts.as_dict() if self.receiver is not None else None,
            "foreign": {"active": len(self.foreign.entities), **dict(self.foreign.counts)},
            "detonations": dict(self.detonations),
        }

    def close(self) -> None:
        """Tell the exercise our entities left, then close the sockets."""
        if self.sender is not None:
            self.sender.deactivate(self._last_time_s)
            self.sender.close()
        if self.receiver is not None:
            self.receiver.close()
