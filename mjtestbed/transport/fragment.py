"""Fragmented manifests (ICD 1.1): split a manifest into numbered parts and reassemble them.

A manifest whose JSON fits one UDP datagram is sent as that JSON, as in ICD 1.0. A larger one is
sent as ``n`` part datagrams, each a 34-byte big-endian header followed by a chunk of the JSON:

====== ==== ============================================================================
offset size field
====== ==== ============================================================================
0      4    magic ``89 4D 4A 50`` (``\\x89MJP``; 0x89 never starts UTF-8 text)
4      1    part format, 1
5      1    flags, 0 (reserved)
6      2    part index ``i``, 0-based
8      2    part count ``n``, 1..65535
10     4    sequence: the sender's manifest counter (wraps at 2**32)
14     8    tick of the manifest
22     4    total: bytes of the whole manifest JSON
26     4    CRC-32 (IEEE 802.3, as zlib) of the whole manifest JSON
30     4    period: the sender's tick period in µs (0: unknown)
34     ..   chunk ``i``: bytes ``[i*S, min((i+1)*S, total))`` of the JSON, ``S = ceil(total/n)``
====== ==== ============================================================================

:class:`Reassembler` holds parts per sender address and hands back the whole JSON only once
every part is in and the CRC matches: a half manifest is never delivered. A manifest still
missing a part one period after its latest part arrived (or when a newer manifest of the same
sender completes first) is dropped as ``incomplete``; a part of a manifest older than one
already delivered or dropped is ``stale``. ``bridge/README.md`` is the normative text.
"""

from __future__ import annotations

import math
import struct
import time
import zlib
from collections import OrderedDict, deque
from collections.abc import Callable, Hashable
from dataclasses import dataclass

from mjtestbed.errors import IcdError
from mjtestbed.icd import MAX_DATAGRAM_BYTES, MAX_MANIFEST_BYTES, DropReason

__all__ = [
    "PART_FORMAT",
    "PART_HEADER_BYTES",
    "PART_MAGIC",
    "PartHeader",
    "Reassembler",
    "is_part",
    "parse_part",
    "split_manifest",
]

PART_MAGIC = b"\x89MJP"
"""First four bytes of every part datagram."""

PART_FORMAT = 1
"""Version of the part header layout."""

_HEADER = struct.Struct(">4sBBHHIQIII")
PART_HEADER_BYTES = _HEADER.size
"""34: bytes of the part header before the chunk."""

_SEQ_MOD = 1 << 32
_MAX_TICK = 2**53

DropFn = Callable[[DropReason, str], None]


@dataclass(frozen=True)
class PartHeader:
    """The decoded header of one part datagram."""

    index: int
    count: int
    sequence: int
    tick: int
    total: int
    crc32: int
    period_us: int

    @property
    def chunk_size(self) -> int:
        """``S``: bytes in every part but the last."""
        return -(-self.total // self.count)

    def chunk_range(self) -> tuple[int, int]:
        """Byte range ``[start, stop)`` of this part's chunk in the whole manifest."""
        size = self.chunk_size
        start = self.index * size
        return start, min(start + size, self.total)


class PartError(IcdError):
    """A part datagram was refused; ``reason`` is the :class:`DropReason`."""

    def __init__(self, reason: DropReason, message: str) -> None:
        super().__init__(message)
        self.reason = reason


def is_part(data: bytes | bytearray | memoryview) -> bool:
    """True when ``data`` starts with the part magic (a part datagram, not JSON)."""
    return data[:4] == PART_MAGIC


def parse_part(
    data: bytes | bytearray | memoryview, max_manifest_bytes: int = MAX_MANIFEST_BYTES
) -> tuple[PartHeader, memoryview]:
    """Decode and check one part datagram.

    Returns:
        The header and the chunk (a view into ``data``).

    Raises:
        PartError: ``bad_part`` for a short or inconsistent header, ``version`` for an unknown
            part format, ``oversized`` for a manifest over ``max_manifest_bytes``, ``truncated``
            for a chunk shorter than the header says.
    """
    view = memoryview(data)
    if len(view) < PART_HEADER_BYTES:
        raise PartError(
            DropReason.BAD_PART,
            f"part datagram of {len(view)} bytes is shorter than the {PART_HEADER_BYTES}-byte "
            "part header",
        )
    magic, fmt, flags, index, count, seq, tick, total, crc, period_us = _HEADER.unpack_from(view)
    if magic != PART_MAGIC:
        raise PartError(DropReason.BAD_PART, f"part magic is {magic!r}, not {PART_MAGIC!r}")
    if fmt != PART_FORMAT:
        raise PartError(
            DropReason.VERSION, f"part format {fmt} is unknown (this receiver reads {PART_FORMAT})"
        )
    if flags != 0:
        raise PartError(DropReason.BAD_PART, f"part flags={flags:#04x}; reserved flags must be 0")
    if count == 0 or index >= count:
        raise PartError(
            DropReason.BAD_PART, f"part index {index} of count {count}: need 0 <= index < count"
        )
    if tick > _MAX_TICK:
        raise PartError(DropReason.BAD_PART, f"part tick {tick} is over 2**53")
    if total > max_manifest_bytes:
        raise PartError(
            DropReason.OVERSIZED,
            f"manifest of {total:,} bytes in parts is over max_manifest_bytes "
            f"{max_manifest_bytes:,}",
        )
    size = -(-total // count) if total else 0
    if total == 0 or (count - 1) * size >= total:
        raise PartError(
            DropReason.BAD_PART, f"{count} parts cannot carry a manifest of {total} bytes"
        )
    header = PartHeader(index, count, seq, tick, total, crc, period_us)
    start, stop = header.chunk_range()
    chunk = view[PART_HEADER_BYTES:]
    if len(chunk) != stop - start:
        reason = DropReason.TRUNCATED if len(chunk) < stop - start else DropReason.BAD_PART
        raise PartError(
            reason,
            f"part {index + 1}/{count} of manifest seq {seq} (tick {tick}) carries {len(chunk)} "
            f"bytes; its header says {stop - start}",
        )
    return header, chunk


def split_manifest(
    data: bytes,
    *,
    sequence: int,
    tick: int,
    period_s: float = 0.0,
    max_datagram_bytes: int = MAX_DATAGRAM_BYTES,
) -> list[bytes]:
    """The datagrams that carry one manifest's JSON: ``[data]`` when it fits one datagram.

    Args:
        data: the manifest's wire JSON.
        sequence: the sender's manifest counter (taken modulo 2**32).
        tick: the manifest's tick.
        period_s: the sender's tick period (receivers wait this long for missing parts).
        max_datagram_bytes: largest datagram to send (1472 keeps parts inside one Ethernet
            frame on a real network; loopback takes the default).

    Raises:
        IcdError: ``max_datagram_bytes`` leaves no room for a chunk, or the manifest needs more
            than 65,535 parts.
    """
    if len(data) <= max_datagram_bytes:
        return [data]
    room = max_datagram_bytes - PART_HEADER_BYTES
    if room < 1 or max_datagram_bytes > MAX_DATAGRAM_BYTES:
        raise IcdError(
            f"max_datagram_bytes={max_datagram_bytes} must be in "
            f"[{PART_HEADER_BYTES + 1}, {MAX_DATAGRAM_BYTES}]"
        )
    total = len(data)
    count = -(-total // room)
    if count > 0xFFFF:
        raise IcdError(f"a manifest of {total:,} bytes needs {count} parts, over 65,535")
    size = -(-total // count)
    period_us = min(max(round(period_s * 1e6), 0), 0xFFFFFFFF) if math.isfinite(period_s) else 0
    crc = zlib.crc32(data)
    seq = sequence % _SEQ_MOD
    view = memoryview(data)
    return [
        _HEADER.pack(PART_MAGIC, PART_FORMAT, 0, i, count, seq, tick, total, crc, period_us)
        + view[i * size : (i + 1) * size]
        for i in range(count)
    ]


def _newer(a: int, b: int) -> bool:
    """Serial-number order (RFC 1982) of 32-bit sequences: ``a`` comes after ``b``."""
    return a != b and (a - b) % _SEQ_MOD < _SEQ_MOD // 2


class _Pending:
    __slots__ = ("chunks", "deadline", "first_of_source", "have", "header", "period")

    def __init__(self, header: PartHeader, period: float, first_of_source: bool) -> None:
        self.header = header
        self.chunks: list[bytes | None] = [None] * header.count
        self.have = 0
        self.period = period
        self.deadline = 0.0
        self.first_of_source = first_of_source

    def describe(self) -> str:
        h = self.header
        return f"manifest seq {h.sequence} (tick {h.tick}): {self.have} of {h.count} parts"


class _Source:
    __slots__ = ("delivered", "last_done", "pending")

    def __init__(self) -> None:
        self.pending: OrderedDict[int, _Pending] = OrderedDict()
        self.last_done: int | None = None
        self.delivered: deque[int] = deque(maxlen=8)


class Reassembler:
    """Collect part datagrams per sender and return whole manifests (never a half one).

    Args:
        drop: called with ``(reason, message)`` for every refused part or dropped manifest.
        default_timeout_s: how long to wait after a manifest's latest part for the missing ones
            when its header gives no period (otherwise one period).
        max_pending: manifests in progress per sender; more abandon the oldest (``incomplete``).
        max_sources: senders tracked; more forget the least recently heard one.
        max_manifest_bytes: parts announcing a larger manifest are refused (``oversized``).
        clock: monotonic clock, seconds.

    ``joined_mid_manifest`` counts the first manifest of a sender that could not complete
    because the receiver started after its first part was sent: not a drop, no data was lost
    after the receiver started listening.
    """

    def __init__(
        self,
        drop: DropFn,
        *,
        default_timeout_s: float = 0.1,
        max_pending: int = 4,
        max_sources: int = 64,
        max_manifest_bytes: int = MAX_MANIFEST_BYTES,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if not default_timeout_s > 0:
            raise IcdError(f"default_timeout_s={default_timeout_s} must be > 0")
        if max_pending < 1 or max_sources < 1:
            raise IcdError("max_pending and max_sources must be >= 1")
        self._drop = drop
        self.default_timeout_s = float(default_timeout_s)
        self.max_pending = int(max_pending)
        self.max_sources = int(max_sources)
        self.max_manifest_bytes = int(max_manifest_bytes)
        self._clock = clock
        self._sources: OrderedDict[Hashable, _Source] = OrderedDict()
        self.parts = 0
        self.completed = 0
        self.joined_mid_manifest = 0

    @property
    def pending(self) -> int:
        """Manifests in progress (some parts in, some missing)."""
        return sum(len(s.pending) for s in self._sources.values())

    def feed(
        self,
        data: bytes | bytearray | memoryview,
        source: Hashable = None,
        now: float | None = None,
    ) -> bytes | None:
        """Take one part datagram; return the whole manifest JSON when this part completes it.

        Never raises: a refused part is reported to ``drop`` and ``None`` is returned.
        """
        self.parts += 1
        try:
            header, chunk = parse_part(data, self.max_manifest_bytes)
        except PartError as exc:
            self._drop(exc.reason, str(exc))
            return None
        now = self._clock() if now is None else now
        src = self._sources.get(source)
        if src is None:
            src = self._sources[source] = _Source()
            if len(self._sources) > self.max_sources:
                _, old = self._sources.popitem(last=False)
                for p in old.pending.values():
                    self._abandon(p, "its sender was forgotten (too many senders)")
        else:
            self._sources.move_to_end(source)
        seq = header.sequence
        part = f"part {header.index + 1}/{header.count}"
        if src.last_done is not None and not _newer(seq, src.last_done):
            if seq in src.delivered:
                self._drop(
                    DropReason.DUPLICATE,
                    f"{part} of manifest seq {seq} (tick {header.tick}) came again after the "
                    "manifest was delivered",
                )
            else:
                self._drop(
                    DropReason.STALE,
                    f"{part} of manifest seq {seq} (tick {header.tick}) is older than manifest "
                    f"seq {src.last_done}, already delivered or dropped",
                )
            return None
        pending = src.pending.get(seq)
        if pending is None:
            period = header.period_us / 1e6 if header.period_us else self.default_timeout_s
            first = src.last_done is None and not src.pending
            pending = src.pending[seq] = _Pending(header, period, first)
            while len(src.pending) > self.max_pending:
                _, oldest = src.pending.popitem(last=False)
                self._retire(src, oldest, f"over max_pending={self.max_pending} in progress")
        else:
            h = pending.header
            if (h.count, h.total, h.crc32, h.tick) != (
                header.count,
                header.total,
                header.crc32,
                header.tick,
            ):
                self._drop(
                    DropReason.BAD_PART,
                    f"{part} of manifest seq {seq} says count {header.count}, total "
                    f"{header.total}, tick {header.tick}; its first part said count {h.count}, "
                    f"total {h.total}, tick {h.tick}",
                )
                return None
        if pending.chunks[header.index] is not None:
            self._drop(
                DropReason.DUPLICATE, f"{part} of manifest seq {seq} (tick {header.tick}) twice"
            )
            return None
        pending.chunks[header.index] = bytes(chunk)
        pending.have += 1
        # One period from the latest part: a sender preempted between two parts is not a loss.
        pending.deadline = now + pending.period
        if pending.have < header.count:
            return None
        del src.pending[seq]
        for other_seq in [s for s in src.pending if _newer(seq, s)]:
            self._retire(src, src.pending.pop(other_seq), f"overtaken by manifest seq {seq}")
        if src.last_done is None or _newer(seq, src.last_done):
            src.last_done = seq
        src.delivered.append(seq)
        whole = b"".join(pending.chunks)  # type: ignore[arg-type]
        if zlib.crc32(whole) != header.crc32:
            self._drop(
                DropReason.DIGEST,
                f"manifest seq {seq} (tick {header.tick}): CRC-32 of the {header.count} parts is "
                f"{zlib.crc32(whole):#010x}, the header says {header.crc32:#010x}",
            )
            return None
        self.completed += 1
        return whole

    def expire(self, now: float | None = None) -> int:
        """Drop every manifest whose missing parts are overdue; returns how many."""
        now = self._clock() if now is None else now
        n = 0
        for src in self._sources.values():
            for seq in [s for s, p in src.pending.items() if p.deadline < now]:
                self._retire(src, src.pending.pop(seq), "a part is missing one period later")
                n += 1
        return n

    def _retire(self, src: _Source, pending: _Pending, why: str) -> None:
        seq = pending.header.sequence
        if src.last_done is None or _newer(seq, src.last_done):
            src.last_done = seq
        self._abandon(pending, why)

    def _abandon(self, pending: _Pending, why: str) -> None:
        if pending.first_of_source and pending.chunks[0] is None:
            self.joined_mid_manifest += 1  # started listening after its first part was sent
            return
        self._drop(DropReason.INCOMPLETE, f"{pending.describe()}; {why}")
