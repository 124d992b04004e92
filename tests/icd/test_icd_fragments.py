"""Fragmented manifests (ICD 1.1): numbered parts, reassembly, and every way parts go wrong."""

from __future__ import annotations

import math
import random
import socket
import struct
import threading
import time
import zlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mjtestbed.errors import IcdError
from mjtestbed.icd import (
    MAX_DATAGRAM_BYTES,
    DropReason,
    ScenarioManifest,
    example_manifest,
    parse_manifest,
)
from mjtestbed.icd import fast as icd_fast
from mjtestbed.transport import ManifestPublisher, ManifestReceiver
from mjtestbed.transport.fragment import (
    PART_HEADER_BYTES,
    PART_MAGIC,
    Reassembler,
    is_part,
    parse_part,
    split_manifest,
)


def full_precision_manifest(n: int, tick: int = 0, seed: int = 1) -> ScenarioManifest:
    """``n`` entities with full float64 values and every optional field (what physics gives)."""
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(n):
        yaw = float(rng.uniform(-math.pi, math.pi))
        rows.append(
            dict(
                id=f"vehicle-{i:04d}",
                kind="TRACKED_VEHICLE",
                position_m=tuple(float(v) for v in rng.uniform(-999.0, 999.0, 3)),
                quat_wxyz=(math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)),
                velocity_mps=tuple(float(v) for v in rng.normal(size=3)),
                fuel_pct=float(rng.uniform(0.0, 100.0)),
                ammo=int(rng.integers(0, 1000)),
                status="NOMINAL",
                speed_mps=float(rng.uniform(0.0, 10.0)),
                slope_deg=float(rng.uniform(0.0, 40.0)),
                heading_deg=float(rng.uniform(0.0, 360.0)),
            )
        )
    base = example_manifest(0, tick=tick)
    fields = {name: getattr(base, name) for name in ScenarioManifest.model_fields}
    fields["world_bounds"] = dict(
        x_min_m=-1000.0, y_min_m=-1000.0, x_max_m=1000.0, y_max_m=1000.0, z_min_m=-1000.0,
        z_max_m=1000.0,
    )  # fmt: skip
    return ScenarioManifest(**{**fields, "entities": rows})


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


class Drops:
    def __init__(self) -> None:
        self.seen: list[tuple[DropReason, str]] = []

    def __call__(self, reason: DropReason, message: str) -> None:
        self.seen.append((reason, message))

    def reasons(self) -> list[str]:
        return [r.value for r, _ in self.seen]


@pytest.fixture(scope="module")
def big_wire() -> bytes:
    return full_precision_manifest(400, tick=7).to_json_bytes()


def parts_of(data: bytes, seq: int = 1, tick: int = 7, period_s: float = 1 / 60) -> list[bytes]:
    return split_manifest(data, sequence=seq, tick=tick, period_s=period_s)


def reassembler() -> tuple[Reassembler, Drops, Clock]:
    drops, clock = Drops(), Clock()
    return Reassembler(drops, clock=clock), drops, clock


# --------------------------------------------------------------------------- the part format


def test_small_manifest_stays_one_plain_datagram_and_large_one_is_numbered_parts(big_wire):
    small = example_manifest(5).to_json_bytes()
    assert split_manifest(small, sequence=1, tick=1) == [small]
    parts = parts_of(big_wire)
    assert len(parts) == math.ceil(len(big_wire) / (MAX_DATAGRAM_BYTES - PART_HEADER_BYTES))
    assert all(len(p) <= MAX_DATAGRAM_BYTES and is_part(p) for p in parts)
    header, _ = parse_part(parts[1])
    assert (header.index, header.count, header.sequence, header.tick) == (1, len(parts), 1, 7)
    assert header.total == len(big_wire) and header.crc32 == zlib.crc32(big_wire)
    assert header.period_us == round(1e6 / 60)
    assert b"".join(parse_part(p)[1] for p in parts) == big_wire
    # 0x89 is never the first byte of UTF-8 text: an ICD 1.0 receiver drops a part as non_utf8.
    with pytest.raises(UnicodeDecodeError):
        parts[0].decode("utf-8")


def test_mtu_sized_parts():
    data = example_manifest(60).to_json_bytes()
    parts = split_manifest(data, sequence=5, tick=0, max_datagram_bytes=1472)
    assert len(parts) > 10 and all(len(p) <= 1472 for p in parts)
    r, drops, _ = reassembler()
    out = [r.feed(p, "a") for p in parts]
    assert out[-1] == data and out[:-1] == [None] * (len(parts) - 1) and drops.seen == []
    with pytest.raises(IcdError, match="max_datagram_bytes"):
        split_manifest(data, sequence=1, tick=0, max_datagram_bytes=PART_HEADER_BYTES)


# --------------------------------------------------------------------------- reassembly rules


def test_shuffled_parts_give_the_manifest_once(big_wire):
    parts = parts_of(big_wire)
    random.Random(3).shuffle(parts)
    r, drops, _ = reassembler()
    out = [r.feed(p, "a") for p in parts]
    assert [o for o in out if o is not None] == [big_wire]
    assert out[-1] == big_wire and drops.seen == [] and r.pending == 0


def test_duplicated_parts_are_counted_and_the_manifest_is_delivered_once(big_wire):
    parts = parts_of(big_wire)
    r, drops, _ = reassembler()
    out = [r.feed(p, "a") for p in [parts[0], parts[0], *parts[1:], parts[2]]]
    assert [o for o in out if o is not None] == [big_wire]
    assert drops.reasons() == ["duplicate", "duplicate"]
    assert "after the manifest was delivered" in drops.seen[1][1]


def test_missing_part_drops_the_manifest_after_one_period_and_its_late_part_is_stale(big_wire):
    parts = parts_of(big_wire)
    r, drops, clock = reassembler()
    assert all(r.feed(p, "a") is None for p in parts[:-1])
    clock.t += 0.5 / 60
    assert r.expire() == 0 and r.pending == 1  # within one period: still waiting
    clock.t += 0.6 / 60
    assert r.expire() == 1 and r.pending == 0
    assert drops.reasons() == ["incomplete"]
    assert f"{len(parts) - 1} of {len(parts)} parts" in drops.seen[0][1]
    assert r.feed(parts[-1], "a") is None  # never a half manifest, never a late one
    assert drops.reasons() == ["incomplete", "stale"]


def test_truncated_part_is_refused_and_the_manifest_never_delivered(big_wire):
    parts = parts_of(big_wire)
    r, drops, clock = reassembler()
    out = [r.feed(p, "a") for p in [*parts[:-1], parts[-1][:-100]]]
    assert out == [None] * len(parts)
    assert drops.reasons() == ["truncated"]
    clock.t += 1.0
    r.expire()
    assert drops.reasons() == ["truncated", "incomplete"]


def test_two_interleaved_manifests_both_complete_in_order(big_wire):
    other = full_precision_manifest(400, tick=8, seed=2).to_json_bytes()
    a, b = parts_of(big_wire, seq=1, tick=7), parts_of(other, seq=2, tick=8)
    r, drops, _ = reassembler()
    interleaved = [p for pair in zip(a, b, strict=True) for p in pair]
    out = [o for o in (r.feed(p, "a") for p in interleaved) if o is not None]
    assert out == [big_wire, other] and drops.seen == []


def test_newer_manifest_completing_first_makes_the_older_incomplete_and_its_parts_stale(big_wire):
    other = full_precision_manifest(400, tick=8, seed=2).to_json_bytes()
    a, b = parts_of(big_wire, seq=1, tick=7), parts_of(other, seq=2, tick=8)
    r, drops, _ = reassembler()
    assert r.feed(a[0], "a") is None
    out = [r.feed(p, "a") for p in b]
    assert out[-1] == other
    assert drops.reasons() == ["incomplete"] and "overtaken by manifest seq 2" in drops.seen[0][1]
    assert all(r.feed(p, "a") is None for p in a[1:])
    assert drops.reasons() == ["incomplete"] + ["stale"] * (len(a) - 1)


def test_parts_from_two_senders_do_not_mix(big_wire):
    other = full_precision_manifest(400, tick=8, seed=2).to_json_bytes()
    a, b = parts_of(big_wire, seq=1), parts_of(other, seq=1)  # same sequence number
    r, drops, _ = reassembler()
    out = [r.feed(p, src) for pa, pb in zip(a, b, strict=True) for p, src in ((pa, 1), (pb, 2))]
    assert [o for o in out if o is not None] == [big_wire, other] and drops.seen == []


def test_digest_mismatch_and_contradicting_headers_are_refused(big_wire):
    parts = parts_of(big_wire)
    bad = bytearray(parts[1])
    bad[PART_HEADER_BYTES + 10] ^= 0x01  # one bit of the payload flipped in transit
    r, drops, _ = reassembler()
    out = [r.feed(p, "a") for p in [parts[0], bytes(bad), *parts[2:]]]
    assert out == [None] * len(parts) and drops.reasons() == ["digest"]
    liar = bytearray(parts_of(big_wire, seq=9)[1])
    struct.pack_into(">Q", liar, 14, 8)  # says tick 8 where its first part said tick 7
    r.feed(parts_of(big_wire, seq=9)[0], "a")
    assert r.feed(bytes(liar), "a") is None
    assert drops.reasons() == ["digest", "bad_part"]


def test_receiver_started_mid_manifest_is_not_a_loss(big_wire):
    parts = parts_of(big_wire, seq=1)
    r, drops, clock = reassembler()
    r.feed(parts[-1], "a")  # the rest was sent before we listened
    nxt = parts_of(big_wire, seq=2)
    out = [r.feed(p, "a") for p in nxt]
    assert out[-1] == big_wire
    clock.t += 1.0
    r.expire()
    assert drops.seen == [] and r.joined_mid_manifest == 1


def test_sequence_numbers_wrap(big_wire):
    r, drops, _ = reassembler()
    for seq in (2**32 - 2, 2**32 - 1, 0, 1):
        assert [r.feed(p, "a") for p in parts_of(big_wire, seq=seq)][-1] == big_wire
    assert drops.seen == []
    assert r.feed(parts_of(big_wire, seq=2**32 - 3)[0], "a") is None  # older than all four
    assert r.feed(parts_of(big_wire, seq=2**32 - 1)[0], "a") is None  # delivered already
    assert drops.reasons() == ["stale", "duplicate"]


def test_too_many_manifests_in_progress_drop_the_oldest(big_wire):
    drops, clock = Drops(), Clock()
    r = Reassembler(drops, clock=clock, max_pending=2)
    for seq in (1, 2, 3):
        r.feed(parts_of(big_wire, seq=seq)[0], "a")
    assert drops.reasons() == ["incomplete"] and "max_pending=2" in drops.seen[0][1]


# --------------------------------------------------------------------------- fuzzing the header


_FIELDS = st.tuples(
    st.sampled_from([PART_MAGIC]),
    st.integers(0, 255),
    st.integers(0, 255),
    st.integers(0, 0xFFFF),
    st.integers(0, 0xFFFF),
    st.integers(0, 0xFFFFFFFF),
    st.integers(0, 2**64 - 1),
    st.integers(0, 0xFFFFFFFF),
    st.integers(0, 0xFFFFFFFF),
    st.integers(0, 0xFFFFFFFF),
)


@settings(max_examples=400, deadline=None, derandomize=True)
@given(fields=_FIELDS, tail=st.binary(max_size=300))
def test_fuzzed_part_headers_are_counted_never_raised(fields, tail):
    drops, clock = Drops(), Clock()
    r = Reassembler(drops, clock=clock)
    data = struct.pack(">4sBBHHIQIII", *fields) + tail
    whole = r.feed(data, "fuzz")
    clock.t += 10.0
    r.expire()
    if whole is not None:  # only a self-consistent single-part "manifest" can complete
        assert zlib.crc32(whole) == fields[8] and len(whole) == fields[7]
    else:
        assert len(drops.seen) == 1
    assert all(isinstance(reason, DropReason) for reason, _ in drops.seen)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(
    index=st.integers(0, 3),
    offset=st.integers(0, PART_HEADER_BYTES + 40),
    value=st.integers(0, 255),
    cut=st.integers(0, 2000),
)
def test_mutated_parts_never_deliver_wrong_bytes(big_wire, index, offset, value, cut):
    parts = parts_of(big_wire)
    bad = bytearray(parts[min(index, len(parts) - 1)])
    bad[offset] = value
    mutated = [bytes(bad) if i == index else p for i, p in enumerate(parts)]
    if cut:
        mutated[-1] = mutated[-1][:-cut]
    r, drops, clock = reassembler()
    out = [o for o in (r.feed(p, "a") for p in mutated) if o is not None]
    clock.t += 1.0
    r.expire()
    assert out in ([], [big_wire])
    assert out or drops.seen  # a manifest that did not arrive is always accounted for


def test_short_and_foreign_datagrams_are_bad_parts():
    r, drops, _ = reassembler()
    assert r.feed(PART_MAGIC + b"\x01", "a") is None
    assert r.feed(b"", "a") is None
    header = struct.pack(">4sBBHHIQIII", PART_MAGIC, 2, 0, 0, 2, 1, 0, 10, 0, 0)
    assert r.feed(header + b"x" * 5, "a") is None
    assert drops.reasons() == ["bad_part", "bad_part", "version"]


# --------------------------------------------------------------------------- over real UDP


def _receive_all(rx: ManifestReceiver, expect: int, timeout_s: float = 20.0) -> list:
    got: list = []
    deadline = time.monotonic() + timeout_s
    while len(got) < expect and time.monotonic() < deadline:
        rx.wait(0.05)
        got += rx.poll()
    return got


class Drain(threading.Thread):
    """Poll a receiver while the test sends (a large manifest outgrows a small socket buffer)."""

    def __init__(self, rx: ManifestReceiver, expect: int) -> None:
        super().__init__(daemon=True)
        self.rx, self.expect, self.got = rx, expect, []

    def run(self) -> None:
        self.got = _receive_all(self.rx, self.expect)


@pytest.mark.parametrize("n", [1, 159, 160, 1000, 5000])
@pytest.mark.parametrize("fast", [True, False], ids=["fast", "pydantic"])
def test_round_trip_over_udp(n, fast):
    manifest = full_precision_manifest(n, tick=3)
    wire = manifest.to_json_bytes()
    one_datagram = len(wire) <= MAX_DATAGRAM_BYTES
    assert one_datagram == (n <= 159)  # 159 full-precision entities are the most in one datagram
    with ManifestReceiver(port=0, fast=fast) as rx, ManifestPublisher(rx.address, 60) as pub:
        drain = Drain(rx, 1)
        drain.start()
        pub.publish(manifest)
        drain.join(30)
        got = drain.got
        assert rx.stats.dropped_total == 0, rx.stats.last_error
    assert len(got) == 1
    back = got[0].to_model() if fast else got[0]
    assert back == manifest
    assert rx.stats.parts == (0 if one_datagram else pub.stats.parts)
    assert pub.stats.messages == 1 and pub.stats.sent == (1 if one_datagram else pub.stats.parts)


def test_receiver_counts_part_faults_from_the_socket(big_wire):
    # a, b and c announce a 2 s period: on a loaded machine the sends between the parts of
    # one of them may take longer than a 1/60 s tick, which would make it incomplete.
    a = parts_of(big_wire, seq=1, tick=7, period_s=2.0)
    b = parts_of(full_precision_manifest(400, tick=8, seed=2).to_json_bytes(), seq=2, tick=8,
                 period_s=2.0)  # fmt: skip
    c = parts_of(full_precision_manifest(400, tick=9, seed=3).to_json_bytes(), seq=3, tick=9,
                 period_s=2.0)  # fmt: skip
    stream = [a[1], a[0], a[0], *a[2:]]  # shuffled and duplicated: delivered once
    stream += [b[0], c[0], b[1], c[1]]  # interleaved: delivered in order
    stream += [p for p in b[2:]] + [p for p in c[2:]]
    d = parts_of(big_wire, seq=4, tick=10)
    stream += d[:-1]  # missing its last part: incomplete after one period
    stream += [d[-1][:-50]]  # truncated
    with (
        ManifestReceiver(port=0, fast=True) as rx,
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw,
    ):
        raw.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
        got: list = []
        for p in stream:
            raw.sendto(p, rx.address)
            got += rx.poll()
        time.sleep(0.1)  # more than one period (1/60 s) after d's first part
        got += _receive_all(rx, 3, timeout_s=0.5)
        stats = rx.stats
    assert [m.tick for m in got] == [7, 8, 9]
    assert stats.accepted == 3 and stats.parts == len(stream)
    assert stats.dropped == {"duplicate": 1, "truncated": 1, "incomplete": 1}
    assert stats.pending == 0


def test_fast_decoder_refuses_a_reassembled_invalid_manifest_with_the_models_reason():
    m = full_precision_manifest(300)
    bad = m.to_json_bytes().replace(b'"fuel_pct":', b'"fuel_pct":-', 1)
    with pytest.raises(Exception) as ref:
        parse_manifest(bad)
    with pytest.raises(Exception) as fast:
        icd_fast.decode(ScenarioManifest, bad)
    assert fast.value.reason is ref.value.reason is DropReason.SCHEMA_INVALID
    assert str(fast.value) == str(ref.value)


# --------------------------------------------------------------------------- the listeners


def test_twin_listen_renders_reassembled_manifests(tmp_path):
    from mjtestbed.twin import TwinRenderer, TwinSession, run_udp

    session = TwinSession(TwinRenderer(None, max_px=120), tmp_path)
    ready = threading.Event()
    addr: list = []
    result: dict = {}

    def run() -> None:
        result["report"] = run_udp(
            session,
            port=0,
            idle_timeout_s=0.5,
            duration_s=20.0,
            on_ready=lambda a: (addr.append(a), ready.set()),
        )

    th = threading.Thread(target=run)
    th.start()
    assert ready.wait(10.0)
    with ManifestPublisher(addr[0], rate_hz=20) as pub:
        for k in range(3):
            pub.publish(example_manifest(300, tick=k, seed=k))
        assert pub.stats.parts > 3
    th.join(30.0)
    report = result["report"]
    assert report.valid == 3 and report.invalid_total == 0
    assert report.frame_ticks == [0, 1, 2]


def test_listen_cli_reassembles_and_fails_on_an_incomplete_manifest(tmp_path):
    import json
    import re
    import subprocess
    import sys

    arrivals = tmp_path / "arrivals.txt"
    proc = subprocess.Popen(
        [sys.executable, "-m", "mjtestbed", "listen", "--port", "0", "--duration", "4",
         "--summary-json", "--log-arrivals", str(arrivals)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )  # fmt: skip
    try:
        port = int(re.search(r":(\d+) \(UDP\)", proc.stderr.readline()).group(1))
        with ManifestPublisher(("127.0.0.1", port), rate_hz=30) as pub:
            for k in range(5):
                pub.publish(example_manifest(400, tick=k, seed=k))
        lost = parts_of(example_manifest(400, tick=9).to_json_bytes(), seq=77, tick=9)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
            for p in lost[:-1]:
                raw.sendto(p, ("127.0.0.1", port))
        out, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert "Traceback" not in err
    summary = json.loads(out.strip().splitlines()[-1])["summary"]
    assert summary["valid_manifests"] == 5 and summary["codec"] == "fast"
    assert summary["invalid"]["incomplete"] == 1 and summary["invalid_total"] == 1
    assert summary["parts"] == pub.stats.parts + len(lost) - 1
    assert summary["verdict"].startswith("FAIL") and proc.returncode == 1
    ticks = [int(line.split()[0]) for line in arrivals.read_text().splitlines()]
    assert ticks == [0, 1, 2, 3, 4]
