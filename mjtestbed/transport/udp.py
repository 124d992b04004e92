"""UDP bridges of the ICD: manifests out on 3000, telemetry in on 3001, SUT commands in on 3002.

Senders accept only validated :class:`~mjtestbed.icd.Message` instances (the bytes were produced
and size-checked during validation), so an invalid message can never leave the process. A
manifest larger than one datagram is sent as numbered parts (:mod:`mjtestbed.transport.fragment`)
and :class:`ManifestReceiver` reassembles them. Receivers are non-blocking:
:meth:`DatagramReceiver.poll` drains the socket and returns the valid messages; every refused
datagram (or manifest) is counted under its :class:`~mjtestbed.icd.DropReason`, logged once per
reason, and never raised into the caller's loop. Senders never block either: a listener that
reads too slowly loses datagrams in its own socket buffer, never the sender's pace.
"""

from __future__ import annotations

import logging
import select
import socket
import time
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

from mjtestbed.errors import IcdError
from mjtestbed.icd import (
    MAX_DATAGRAM_BYTES,
    MAX_MANIFEST_BYTES,
    DropReason,
    IcdParseError,
    Message,
    ScenarioManifest,
    SutCommand,
    TelemetryPacket,
    parse_message,
)
from mjtestbed.transport.fragment import PART_MAGIC, Reassembler, split_manifest

__all__ = [
    "COMMAND_PORT",
    "DEFAULT_HOST",
    "MANIFEST_PORT",
    "TELEMETRY_PORT",
    "DatagramReceiver",
    "DatagramSender",
    "ManifestPublisher",
    "ManifestReceiver",
    "PublisherStats",
    "ReceiverStats",
    "SutCommandReceiver",
    "SutCommandSender",
    "TelemetryReceiver",
    "TelemetrySender",
    "parse_target",
]

log = logging.getLogger(__name__)

DEFAULT_HOST = "127.0.0.1"
MANIFEST_PORT = 3000
TELEMETRY_PORT = 3001
COMMAND_PORT = 3002

MIN_RATE_HZ = 1.0
MAX_RATE_HZ = 1000.0

_M = TypeVar("_M", bound=Message)
Target = tuple[str, int]


def parse_target(target: str | Target | int, default_host: str = DEFAULT_HOST) -> Target:
    """Normalise ``"host:port"``, ``"[v6]:port"``, ``(host, port)`` or a bare port number.

    Raises:
        IcdError: the port is not in 0..65535 or the text is not ``host:port``.
    """
    if isinstance(target, int) and not isinstance(target, bool):
        host, port = default_host, target
    elif isinstance(target, tuple) and len(target) == 2:
        host, port = str(target[0]), target[1]
    elif isinstance(target, str):
        text = target.strip()
        if text.startswith("["):
            host, sep, rest = text[1:].partition("]:")
        else:
            host, sep, rest = text.rpartition(":")
        if not sep or not rest.isdigit():
            raise IcdError(f"target={target!r} is not host:port")
        host, port = host or default_host, int(rest)
    else:
        raise IcdError(f"target={target!r} is not host:port, (host, port) or a port number")
    if not isinstance(port, int) or not 0 <= port <= 65535:
        raise IcdError(f"port={port!r} is outside 0..65535")
    return host, port


def _family(host: str) -> socket.AddressFamily:
    return socket.AF_INET6 if ":" in host else socket.AF_INET


# --------------------------------------------------------------------------- sending


@dataclass
class PublisherStats:
    """Counters of a sender, per target: datagrams and messages sent, parts, bytes, late ticks,
    send errors.

    ``sent`` counts datagrams (a fragmented manifest is several); ``messages`` counts messages
    whose every datagram was handed to the socket.
    """

    sent: int = 0
    messages: int = 0
    parts: int = 0
    bytes_sent: int = 0
    late_ticks: int = 0
    send_errors: int = 0
    max_lateness_s: float = 0.0


class DatagramSender:
    """Send validated ICD messages as one UDP datagram each to one or more targets.

    Args:
        targets: ``"host:port"`` strings, ``(host, port)`` tuples or port numbers (on loopback).
        message_type: if given, only instances of this class are accepted.
        max_datagram_bytes: a :class:`ScenarioManifest` larger than this goes out as numbered
            parts of at most this size (1472 keeps each inside an Ethernet frame); other
            messages over it are refused.
        period_s: the tick period announced in part headers (receivers wait this long for a
            missing part); 0 lets them use their default.

    Network errors (no route, buffer full) are counted in ``stats.send_errors`` and logged once;
    they are not raised, so a missing listener never stops the kernel.
    """

    def __init__(
        self,
        targets: Iterable[str | Target | int] | str | Target | int,
        message_type: type[Message] | None = None,
        *,
        max_datagram_bytes: int = MAX_DATAGRAM_BYTES,
        period_s: float = 0.0,
    ) -> None:
        if isinstance(targets, str | int) or (
            isinstance(targets, tuple) and len(targets) == 2 and isinstance(targets[1], int)
        ):
            targets = [targets]  # type: ignore[list-item]
        self.targets: list[Target] = [parse_target(t) for t in targets]  # type: ignore[union-attr]
        if not self.targets:
            raise IcdError("targets is empty; give at least one host:port")
        self.message_type = message_type
        if not 64 <= max_datagram_bytes <= MAX_DATAGRAM_BYTES:
            raise IcdError(
                f"max_datagram_bytes={max_datagram_bytes} is outside [64, {MAX_DATAGRAM_BYTES}]"
            )
        self.max_datagram_bytes = int(max_datagram_bytes)
        self.period_s = float(period_s)
        self._sequence = 0
        self.stats = PublisherStats()
        self._sockets: dict[socket.AddressFamily, socket.socket] = {}
        for host, _ in self.targets:
            fam = _family(host)
            if fam not in self._sockets:
                sock = socket.socket(fam, socket.SOCK_DGRAM)
                sock.setblocking(False)
                self._sockets[fam] = sock
        self._logged_error = False

    def _payload(self, message: Message) -> list[bytes]:
        """The datagrams of ``message``: one, or the numbered parts of a large manifest."""
        if self.message_type is not None and not isinstance(message, self.message_type):
            raise IcdError(
                f"message is a {type(message).__name__}; this sender sends "
                f"{self.message_type.__name__} only"
            )
        if not isinstance(message, Message):
            raise IcdError(f"message is a {type(message).__name__}, not an ICD message")
        data = message.to_json_bytes()  # raises IcdError when not validated
        return self._datagrams(data, message)

    def _datagrams(self, data: bytes, message: Any) -> list[bytes]:
        if len(data) <= self.max_datagram_bytes:
            return [data]
        # A fast-codec struct names its pydantic model in MODEL.
        model = getattr(type(message), "MODEL", type(message))
        if not issubclass(model, ScenarioManifest):
            raise IcdError(
                f"{type(message).__name__} is {len(data):,} bytes, over the datagram limit "
                f"of {self.max_datagram_bytes:,} bytes; only manifests are sent in parts"
            )
        if len(data) > MAX_MANIFEST_BYTES:
            raise IcdError(
                f"ScenarioManifest is {len(data):,} bytes, over the manifest limit of "
                f"{MAX_MANIFEST_BYTES:,} bytes; it cannot be sent"
            )
        self._sequence += 1
        return split_manifest(
            data,
            sequence=self._sequence,
            tick=message.tick,
            period_s=self.period_s,
            max_datagram_bytes=self.max_datagram_bytes,
        )

    def send(self, message: Message) -> int:
        """Send one message to every target (a large manifest as its numbered parts).

        Returns:
            The number of targets it was handed to completely.

        Raises:
            IcdError: the message is of the wrong type, not validated, or too large. Nothing is
                sent in that case.
        """
        return self._send_datagrams(self._payload(message))

    def send_bytes(self, data: bytes, message: Any) -> int:
        """Send wire bytes already validated by the fast codec (:mod:`mjtestbed.icd.fast`).

        Args:
            data: the message's wire JSON, from :func:`mjtestbed.icd.fast.encode`.
            message: the validated struct it was encoded from (its ``tick`` numbers the parts).
        """
        self._check_type(message)
        return self._send_datagrams(self._datagrams(data, message))

    def _check_type(self, message: Any) -> None:
        model = getattr(type(message), "MODEL", None)
        if model is None or (self.message_type is not None and model is not self.message_type):
            raise IcdError(
                f"message is a {type(message).__name__}; send_bytes takes a struct of "
                f"mjtestbed.icd.fast for {getattr(self.message_type, '__name__', 'any message')}"
            )

    def _send_datagrams(self, datagrams: list[bytes]) -> int:
        delivered = 0
        for host, port in self.targets:
            sock = self._sockets[_family(host)]
            ok = True
            for data in datagrams:
                try:
                    sock.sendto(data, (host, port))
                except OSError as exc:
                    self.stats.send_errors += 1
                    if not self._logged_error:
                        log.warning("UDP send to %s:%s failed: %s (logged once)", host, port, exc)
                        self._logged_error = True
                    ok = False
                    continue
                self.stats.sent += 1
                self.stats.bytes_sent += len(data)
            if len(datagrams) > 1:
                self.stats.parts += len(datagrams)
            if ok:
                delivered += 1
                self.stats.messages += 1
        return delivered

    def close(self) -> None:
        """Close the sockets."""
        for sock in self._sockets.values():
            sock.close()
        self._sockets.clear()

    def __enter__(self) -> DatagramSender:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class ManifestPublisher(DatagramSender):
    """Publish a :class:`ScenarioManifest` per tick on UDP, paced on a monotonic clock.

    Tick ``k`` (counted from the first :meth:`publish`) is due at ``t0 + k / rate_hz``: deadlines
    do not accumulate sleep error, so the long-run rate is exact. A call that arrives after its
    deadline sends at once and counts as a late tick (``stats.late_ticks``); the schedule is not
    shifted, so the publisher catches up after a stall.

    Args:
        targets: destinations (default ``127.0.0.1:3000``).
        rate_hz: publishing rate, 1 to 1000 Hz (its period is announced in part headers).
        max_datagram_bytes: largest datagram; larger manifests go out as numbered parts.
    """

    def __init__(
        self,
        targets: Iterable[str | Target | int] | str | Target | int = (DEFAULT_HOST, MANIFEST_PORT),
        rate_hz: float = 10.0,
        *,
        max_datagram_bytes: int = MAX_DATAGRAM_BYTES,
    ) -> None:
        if not isinstance(rate_hz, int | float) or not MIN_RATE_HZ <= rate_hz <= MAX_RATE_HZ:
            raise IcdError(f"rate_hz={rate_hz!r} is outside [{MIN_RATE_HZ:g}, {MAX_RATE_HZ:g}]")
        super().__init__(
            targets,
            message_type=ScenarioManifest,
            max_datagram_bytes=max_datagram_bytes,
            period_s=1.0 / float(rate_hz),
        )
        self.rate_hz = float(rate_hz)
        self._t0: float | None = None
        self._k = 0
        self.sent_at: float | None = None
        """``time.monotonic()`` when the last :meth:`publish` began sending (after its wait)."""

    @property
    def ticks(self) -> int:
        """Ticks published (or attempted) so far."""
        return self._k

    def reset_clock(self) -> None:
        """Start a new schedule at the next :meth:`publish` (after a pause, for example)."""
        self._t0 = None
        self._k = 0

    def next_deadline(self) -> float:
        """Monotonic time (``time.monotonic()``) at which the next tick is due."""
        if self._t0 is None:
            return time.monotonic()
        return self._t0 + self._k * self.period_s

    def publish(self, manifest: ScenarioManifest) -> int:
        """Wait for this tick's deadline, then send ``manifest`` to every target.

        Raises:
            IcdError: the manifest is not a validated ``ScenarioManifest`` or is too large; the
                tick is not consumed and nothing is sent.
        """
        return self._publish(self._payload(manifest))  # refuse before waiting or sending

    def publish_bytes(self, data: bytes, manifest: Any) -> int:
        """:meth:`publish` for wire bytes of :func:`mjtestbed.icd.fast.build_bytes`."""
        self._check_type(manifest)
        return self._publish(self._datagrams(data, manifest))

    def _publish(self, datagrams: list[bytes]) -> int:
        now = time.monotonic()
        if self._t0 is None:
            self._t0 = now
        deadline = self._t0 + self._k * self.period_s
        if now < deadline:
            time.sleep(deadline - now)
        elif self._k > 0 and now > deadline:
            lateness = now - deadline
            self.stats.late_ticks += 1
            self.stats.max_lateness_s = max(self.stats.max_lateness_s, lateness)
        self._k += 1
        self.sent_at = time.monotonic()
        return self._send_datagrams(datagrams)


class TelemetrySender(DatagramSender):
    """Send :class:`TelemetryPacket` datagrams (physics runner, Unreal Chaos mode) to port 3001."""

    def __init__(
        self,
        targets: Iterable[str | Target | int] | str | Target | int = (DEFAULT_HOST, TELEMETRY_PORT),
    ) -> None:
        super().__init__(targets, message_type=TelemetryPacket)


class SutCommandSender(DatagramSender):
    """Send :class:`SutCommand` datagrams (an external SUT) to port 3002."""

    def __init__(
        self,
        targets: Iterable[str | Target | int] | str | Target | int = (DEFAULT_HOST, COMMAND_PORT),
    ) -> None:
        super().__init__(targets, message_type=SutCommand)


# --------------------------------------------------------------------------- receiving


@dataclass
class ReceiverStats:
    """Counters of a receiver.

    ``datagrams`` counts every datagram read, ``parts`` those that were parts of a fragmented
    manifest, ``accepted`` the valid messages delivered. ``dropped`` maps a :class:`DropReason`
    value to its count: refused datagrams and parts, and reassembled manifests refused or
    dropped as ``incomplete``; without parts, ``datagrams`` = ``accepted`` + the sum of
    ``dropped``. ``last_error`` keeps the latest message per reason. ``pending`` is the number
    of manifests still waiting for parts; ``joined_mid_manifest`` the first manifests of a
    sender that had begun before this receiver started (not a loss).
    """

    datagrams: int = 0
    parts: int = 0
    accepted: int = 0
    pending: int = 0
    joined_mid_manifest: int = 0
    bytes_received: int = 0
    dropped: Counter[str] = field(default_factory=Counter)
    last_error: dict[str, str] = field(default_factory=dict)
    socket_errors: int = 0

    @property
    def dropped_total(self) -> int:
        """All refused datagrams."""
        return sum(self.dropped.values())

    def as_dict(self) -> dict[str, object]:
        """JSON-friendly summary (every reason present, zero when none)."""
        return {
            "datagrams": self.datagrams,
            "parts": self.parts,
            "accepted": self.accepted,
            "pending": self.pending,
            "joined_mid_manifest": self.joined_mid_manifest,
            "bytes_received": self.bytes_received,
            "dropped": {r.value: self.dropped.get(r.value, 0) for r in DropReason},
            "socket_errors": self.socket_errors,
        }


class DatagramReceiver(Generic[_M]):
    """Non-blocking UDP receiver of one ICD message type.

    Args:
        message_type: the expected message class.
        host: address to bind (loopback by default; pass ``"0.0.0.0"`` to listen on all).
        port: port to bind; 0 picks a free one (see :attr:`address`).
        max_bytes: datagrams longer than this are dropped as ``oversized``.
        max_per_poll: at most this many datagrams are read by one :meth:`poll`.
        reassemble: collect the numbered parts of fragmented manifests
            (:class:`~mjtestbed.transport.fragment.Reassembler`) and deliver whole ones.
        max_manifest_bytes: with ``reassemble``, larger fragmented manifests are ``oversized``.
        decode: bytes -> message, raising :class:`IcdParseError` (default: the pydantic
            :func:`~mjtestbed.icd.parse_message` of ``message_type``).
    """

    def __init__(
        self,
        message_type: type[_M],
        host: str = DEFAULT_HOST,
        port: int = 0,
        *,
        max_bytes: int = MAX_DATAGRAM_BYTES,
        max_per_poll: int = 4096,
        reassemble: bool = False,
        max_manifest_bytes: int = MAX_MANIFEST_BYTES,
        decode: Callable[[bytes | memoryview], Any] | None = None,
    ) -> None:
        host, port = parse_target((host, port))
        if not 1 <= max_bytes <= MAX_DATAGRAM_BYTES:
            raise IcdError(f"max_bytes={max_bytes} is outside [1, {MAX_DATAGRAM_BYTES}]")
        self.message_type = message_type
        self.max_bytes = max_bytes
        self.max_per_poll = max_per_poll
        self.stats = ReceiverStats()
        self._decode = decode or (lambda data: parse_message(message_type, data))
        self.reassembler = (
            Reassembler(self._drop, max_manifest_bytes=max_manifest_bytes) if reassemble else None
        )
        self._sock = socket.socket(_family(host), socket.SOCK_DGRAM)
        try:
            self._sock.bind((host, port))
        except OSError as exc:
            self._sock.close()
            raise IcdError(f"cannot bind UDP {host}:{port}: {exc.strerror}") from None
        self._sock.setblocking(False)
        try:  # a deeper kernel buffer absorbs bursts between two polls
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 * 1024 * 1024)
        except OSError:
            pass
        self._buf = bytearray(MAX_DATAGRAM_BYTES + 1)
        self._view = memoryview(self._buf)

    @property
    def address(self) -> Target:
        """The bound ``(host, port)``."""
        host, port = self._sock.getsockname()[:2]
        return host, port

    def fileno(self) -> int:
        """The socket's file descriptor (for ``select``)."""
        return self._sock.fileno()

    def wait(self, timeout_s: float) -> bool:
        """Block up to ``timeout_s`` until a datagram is ready; True if one is."""
        try:
            ready, _, _ = select.select([self._sock], [], [], max(timeout_s, 0.0))
        except (OSError, ValueError):
            return False
        return bool(ready)

    def spin(self, until: float) -> bool:
        """Poll without sleeping until a datagram is ready or ``time.monotonic()`` reaches
        ``until``; True if one is (see :class:`~mjtestbed.transport.arrivals.ArrivalClock`)."""
        sock = [self._sock]
        while True:
            try:
                if select.select(sock, [], [], 0)[0]:
                    return True
            except (OSError, ValueError):
                return False
            if time.monotonic() >= until:
                return False

    def _drop(self, reason: DropReason, message: str) -> None:
        key = reason.value
        if key not in self.stats.dropped:
            what = (
                "manifest" if reason in (DropReason.INCOMPLETE, DropReason.DIGEST) else "datagram"
            )
            log.warning("dropped %s %s: %s (logged once per reason)", key, what, message)
        self.stats.dropped[key] += 1
        self.stats.last_error[key] = message

    def poll(self) -> list[_M]:
        """Drain the socket without blocking; return the valid messages in arrival order.

        Never raises: refused datagrams and socket errors are only counted.
        """
        return [msg for msg, _ in self.poll_timed()]

    def poll_timed(self) -> list[tuple[_M, float]]:
        """:meth:`poll`, each message with the ``time.monotonic()`` at which it was validated
        (reassembled first when it came in parts): for latency measurements."""
        out: list[tuple[_M, float]] = []
        reassembler = self.reassembler
        for _ in range(self.max_per_poll):
            try:
                n, sender = self._sock.recvfrom_into(self._buf)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as exc:  # e.g. ICMP errors reported on the socket
                self.stats.socket_errors += 1
                log.debug("UDP receive error: %s", exc)
                break
            self.stats.datagrams += 1
            self.stats.bytes_received += n
            data: bytes | memoryview = self._view[:n]
            if reassembler is not None and self._buf[0] == 0x89 and data[:4] == PART_MAGIC:
                self.stats.parts += 1
                whole = reassembler.feed(data, sender)
                if whole is None:
                    continue
                data = whole
            elif n > self.max_bytes:
                self._drop(DropReason.OVERSIZED, f"{n:,} bytes > max_bytes {self.max_bytes:,}")
                continue
            try:
                msg = self._decode(data)
            except IcdParseError as exc:
                self._drop(exc.reason, str(exc))
                continue
            except Exception as exc:  # a receiver must never raise into the caller's loop
                self._drop(DropReason.SCHEMA_INVALID, f"{type(exc).__name__}: {exc}")
                continue
            self.stats.accepted += 1
            out.append((msg, time.monotonic()))
        if reassembler is not None:
            reassembler.expire()  # after draining: parts already queued get their chance first
            self.stats.pending = reassembler.pending
            self.stats.joined_mid_manifest = reassembler.joined_mid_manifest
        return out

    def latest(self) -> _M | None:
        """Drain the socket and return only the newest valid message (or ``None``)."""
        msgs = self.poll()
        return msgs[-1] if msgs else None

    def close(self) -> None:
        """Close the socket."""
        self._sock.close()

    def __enter__(self) -> DatagramReceiver[_M]:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class ManifestReceiver(DatagramReceiver[ScenarioManifest]):
    """Receive :class:`ScenarioManifest` datagrams and reassemble fragmented ones.

    Listeners bind 127.0.0.1:3000 by default. With ``fast=True`` :meth:`poll` returns the
    validated msgspec structs of :mod:`mjtestbed.icd.fast` (same field names, verdicts and drop
    reasons as the pydantic models, several times faster; ``.to_model()`` gives the
    :class:`ScenarioManifest`); by default it returns :class:`ScenarioManifest` instances.
    """

    def __init__(
        self, host: str = DEFAULT_HOST, port: int = MANIFEST_PORT, *, fast: bool = False, **kw: Any
    ) -> None:
        if fast:
            from mjtestbed.icd import fast as icd_fast

            kw.setdefault("decode", icd_fast.decoder(ScenarioManifest))
        kw.setdefault("reassemble", True)
        super().__init__(ScenarioManifest, host, port, **kw)


class TelemetryReceiver(DatagramReceiver[TelemetryPacket]):
    """Receive :class:`TelemetryPacket` datagrams (the kernel; default bind 127.0.0.1:3001)."""

    def __init__(self, host: str = DEFAULT_HOST, port: int = TELEMETRY_PORT, **kw: int) -> None:
        super().__init__(TelemetryPacket, host, port, **kw)


class SutCommandReceiver(DatagramReceiver[SutCommand]):
    """Receive :class:`SutCommand` datagrams (the kernel; default bind 127.0.0.1:3002)."""

    def __init__(self, host: str = DEFAULT_HOST, port: int = COMMAND_PORT, **kw: int) -> None:
        super().__init__(SutCommand, host, port, **kw)
