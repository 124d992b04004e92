"""Backpressure: a listener that reads too slowly loses datagrams in its own socket buffer.

The kernel's sender is non-blocking and never waits for a listener: every ``sendto`` returns
at once (a full receive buffer on the other side drops the datagram there), so a stuck
listener costs the kernel nothing and the other listeners still get every manifest whole.
``benchmarks/sil.py`` prints the kernel's late ticks with and without such a listener.
"""

from __future__ import annotations

import gc
import socket
import threading

import msgspec

from mjtestbed.icd import ScenarioManifest, TelemetryPacket, TelemetrySource, example_manifest
from mjtestbed.icd import fast as icd_fast
from mjtestbed.kernel import load_config
from mjtestbed.kernel.backends import VehicleState
from mjtestbed.sil.session import SilSession, to_entity_telemetry
from mjtestbed.transport import ManifestPublisher, ManifestReceiver, TelemetrySender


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


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def test_sil_session_with_a_slow_listener_keeps_every_tick_for_the_other_listener():
    """A real session (physics external: this test answers the spawn manifest with the lead's
    telemetry, as an Unreal client would) to a listener that never reads and one that does."""
    stuck = _stuck_listener()
    rx = ManifestReceiver("127.0.0.1", 0, fast=True)
    telemetry_port = _free_udp_port()
    ticks: list[int] = []
    done = threading.Event()

    def read_and_answer() -> None:
        with TelemetrySender(("127.0.0.1", telemetry_port)) as tx:
            while not done.is_set():
                rx.wait(0.05)
                for m in rx.poll():
                    ticks.append(m.tick)
                    if m.tick >= 30:
                        session.stop()  # ends after the current tick
                    if m.tick == 0:  # the spawn manifest: place the lead where it says
                        lead = next(e for e in m.entities if e.id == "vehicle-0")
                        st = VehicleState(lead.position_m, lead.quat_wxyz, (0.0, 0.0, 0.0), 0, 0)
                        tel = to_entity_telemetry("vehicle-0", st)
                        tx.send(
                            TelemetryPacket(
                                scenario_id=m.scenario_id,
                                tick=0,
                                sim_time_s=0.0,
                                source=TelemetrySource.CHAOS,
                                entities=(tel,),
                            )
                        )

    session = SilSession(
        load_config(None),
        rate_hz=20,
        entities=400,
        physics="external",
        manifest_to=[f"{h}:{p}" for h, p in (stuck.getsockname(), rx.address)],
        telemetry_port=telemetry_port,
        command_port=0,
    )
    reader = threading.Thread(target=read_and_answer, daemon=True)
    reader.start()
    watchdog = threading.Timer(90.0, session.stop)
    watchdog.start()
    try:
        stats = session.run().as_dict()
        rx.wait(1.0)
    finally:
        watchdog.cancel()
        done.set()
        reader.join(5)
        kept = _drain(stuck)
        stuck.close()
        rx.close()
    assert gc.isenabled()  # the session's slack collector gave automatic collection back
    n = stats["ticks"]
    assert n >= 30 and stats["entities"] == 401
    sent = stats["manifests_sent"] // 2  # per listener: spawn manifests, tick 0, the ticks
    assert sent == stats["spawn_manifests"] + 1 + n
    assert sorted(set(ticks)) == list(range(n + 1)) and len(ticks) == sent, (
        f"late ticks {stats['late_ticks']}"
    )
    assert rx.stats.dropped_total == 0
    assert kept < sent  # most datagrams of the slow listener were lost in its own buffer
