"""Backpressure: a listener that reads too slowly loses datagrams in its own socket buffer.

The kernel's sender is non-blocking and never waits for a listener: every ``sendto`` returns
at once (a full receive buffer on the other side drops the datagram there), so a stuck
listener costs the kernel nothing and the other listeners still get every manifest whole.
``benchmarks/sil.py`` prints the kernel's late ticks with and without such a listener.
"""

from __future__ import annotations

import socket
import threading

import msgspec

from mjtestbed import icd_fast
from mjtestbed.icd import ScenarioManifest, example_manifest
from mjtestbed.kernel import load_config
from mjtestbed.kernel.sil import SilSession
from mjtestbed.transport import ManifestPublisher, ManifestReceiver


def _stuck_listener() -> socket.socket:
    """A bound socket with a small buffer that nobody reads."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 32 * 1024)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    return sock


def _drain(sock: socket.socket) -> int:
    n = 0
    while True:
        try:
            sock.recv(70_000)
        except BlockingIOError:
            return n
        n += 1


def test_a_listener_that_never_reads_loses_in_its_own_buffer_and_the_sender_never_waits():
    base = icd_fast.decode(ScenarioManifest, example_manifest(n_entities=1000).to_json_bytes())
    stuck = _stuck_listener()
    rx = ManifestReceiver("127.0.0.1", 0, fast=True)
    got = []
    try:
        with ManifestPublisher(
            [stuck.getsockname(), rx.address], rate_hz=1000, max_datagram_bytes=8192
        ) as pub:
            assert all(not s.getblocking() for s in pub._sockets.values())
            for k in range(40):
                msg = msgspec.structs.replace(base, tick=k)
                assert pub.send_bytes(icd_fast.encode(msg), msg) == 2  # handed to both
                got += [m.tick for m in rx.poll()]
            parts_per_manifest = pub.stats.parts // pub.stats.messages
            assert pub.stats.send_errors == 0 and pub.stats.messages == 80
        while len(got) < 40 and rx.wait(2.0):
            got += [m.tick for m in rx.poll()]
        kept = _drain(stuck)
    finally:
        stuck.close()
        rx.close()
    assert got == list(range(40))  # the listener that reads got every manifest whole
    assert parts_per_manifest > 10
    assert kept < 40 * parts_per_manifest // 2  # the stuck one lost most in its own buffer


def test_sil_session_with_a_slow_listener_keeps_every_tick_for_the_other_listener():
    stuck = _stuck_listener()
    rx = ManifestReceiver("127.0.0.1", 0, fast=True)
    ticks: list[int] = []
    done = threading.Event()

    def read() -> None:
        while not done.is_set():
            rx.wait(0.05)
            ticks.extend(m.tick for m in rx.poll())

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    session = SilSession(
        load_config(None),
        rate_hz=20,
        duration_s=1.5,
        entities=400,
        physics="kinematic",
        manifest_to=[f"{h}:{p}" for h, p in (stuck.getsockname(), rx.address)],
        telemetry_port=0,
        command_port=0,
    )
    try:
        stats = session.run().as_dict()
        rx.wait(1.0)
    finally:
        done.set()
        reader.join(5)
        kept = _drain(stuck)
        stuck.close()
        rx.close()
    assert stats["ticks"] == 30 and stats["entities"] == 401
    assert stats["manifests_sent"] == 2 * 31  # tick 0 and 30 ticks to each listener
    assert sorted(ticks) == list(range(31)), f"late ticks {stats['late_ticks']}"
    assert rx.stats.dropped_total == 0
    assert kept < 31  # most datagrams of the slow listener were lost in its own buffer
