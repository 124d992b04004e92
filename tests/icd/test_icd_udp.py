"""UDP bridges on real loopback sockets with ephemeral ports."""

from __future__ import annotations

import json
import socket
import threading
import time

import pytest

from mjtestbed.errors import IcdError
from mjtestbed.icd import (
    DropReason,
    ScenarioManifest,
    example_manifest,
    example_messages,
)
from mjtestbed.transport import (
    DatagramReceiver,
    DatagramSender,
    ManifestPublisher,
    ManifestReceiver,
    SutCommandReceiver,
    SutCommandSender,
    TelemetryReceiver,
    TelemetrySender,
    parse_target,
)


def _drain(rx: DatagramReceiver, want: int, timeout_s: float = 2.0) -> list:
    got: list = []
    deadline = time.monotonic() + timeout_s
    while len(got) < want and time.monotonic() < deadline:
        rx.wait(0.05)
        got.extend(rx.poll())
    return got


def _settle(rx: DatagramReceiver, n_datagrams: int, timeout_s: float = 2.0) -> list:
    """Poll until the receiver has seen ``n_datagrams`` datagrams in total."""
    got: list = []
    deadline = time.monotonic() + timeout_s
    while rx.stats.datagrams < n_datagrams and time.monotonic() < deadline:
        rx.wait(0.05)
        got.extend(rx.poll())
    return got + rx.poll()


@pytest.fixture
def manifest_rx():
    with ManifestReceiver(port=0) as rx:
        yield rx


def test_manifest_round_trip_over_udp(manifest_rx):
    m = example_manifest(100)
    with ManifestPublisher(manifest_rx.address, rate_hz=1000) as pub:
        assert pub.publish(m) == 1
    (back,) = _drain(manifest_rx, 1)
    assert back == m
    assert back.to_json_bytes() == m.to_json_bytes()
    assert manifest_rx.stats.accepted == 1 and manifest_rx.stats.dropped_total == 0


def test_publisher_sends_to_several_targets():
    with ManifestReceiver(port=0) as a, ManifestReceiver(port=0) as b:
        host_a, port_a = a.address
        with ManifestPublisher([f"{host_a}:{port_a}", b.address], rate_hz=100) as pub:
            assert pub.publish(example_manifest(2)) == 2
            assert pub.stats.sent == 2
        assert len(_drain(a, 1)) == 1 and len(_drain(b, 1)) == 1


def test_60hz_pacing_over_2s_stays_within_5_percent(manifest_rx):
    arrivals: list[float] = []
    done = threading.Event()

    def receive() -> None:
        while not done.is_set():
            manifest_rx.wait(0.05)
            arrivals.extend(time.monotonic() for _ in manifest_rx.poll())

    thread = threading.Thread(target=receive, daemon=True)
    thread.start()
    m = example_manifest(20)
    with ManifestPublisher(manifest_rx.address, rate_hz=60) as pub:
        t0 = time.monotonic()
        for k in range(121):  # 120 periods = 2 s
            pub.publish(m.model_copy(update={"tick": k}))
        elapsed = time.monotonic() - t0
    time.sleep(0.1)
    done.set()
    thread.join(2.0)
    rate_sent = 120 / elapsed
    assert abs(rate_sent - 60.0) / 60.0 < 0.05, rate_sent
    assert len(arrivals) == 121
    rate_received = (len(arrivals) - 1) / (arrivals[-1] - arrivals[0])
    assert abs(rate_received - 60.0) / 60.0 < 0.05, rate_received


def test_pacing_has_no_cumulative_drift_and_counts_late_ticks(manifest_rx):
    m = example_manifest(1)
    with ManifestPublisher(manifest_rx.address, rate_hz=100) as pub:
        t0 = time.monotonic()
        for k in range(40):
            if k == 10:
                time.sleep(0.15)  # a stall of 15 periods: the next ticks are late
            pub.publish(m)
        elapsed = time.monotonic() - t0
        assert pub.stats.late_ticks >= 1
        assert pub.stats.max_lateness_s >= 0.1
        # Deadlines stay t0 + k/rate: the stall is caught up, not added to the run time
        # (with drift the run would take 0.39 + 0.15 s).
        assert elapsed == pytest.approx(39 / 100, abs=0.06)


@pytest.mark.parametrize("rate", [0.5, 1000.5, 0])
def test_rate_must_lie_between_1_and_1000_hz(rate):
    with pytest.raises(IcdError, match="rate_hz"):
        ManifestPublisher(("127.0.0.1", 9), rate_hz=rate)


def test_invalid_model_is_rejected_before_anything_is_sent(manifest_rx):
    with ManifestPublisher(manifest_rx.address, rate_hz=1000) as pub:
        fake = ScenarioManifest.model_construct(scenario_id="x", tick=-1, entities=())
        with pytest.raises(IcdError, match="not validated"):
            pub.publish(fake)
        with pytest.raises(IcdError, match="sends ScenarioManifest only"):
            pub.publish(example_messages()["telemetry_packet"])  # type: ignore[arg-type]
        with (
            pytest.raises(IcdError, match="only manifests are sent in parts"),
            DatagramSender(manifest_rx.address, max_datagram_bytes=500) as small,
        ):
            small.send(example_messages()["telemetry_packet"])
        with pytest.raises(IcdError, match="message is a dict"):
            pub.send({"tick": 1})  # type: ignore[arg-type]
        assert pub.stats.sent == 0 and pub.ticks == 0
    time.sleep(0.1)
    assert manifest_rx.poll() == []
    assert manifest_rx.stats.datagrams == 0


def test_bad_datagrams_are_counted_and_dropped_while_valid_ones_keep_arriving():
    good = example_manifest(5)
    text = good.to_json_bytes()
    nan = text.replace(b'"fog_density":0.15', b'"fog_density":NaN')
    assert nan != text
    bad_fuel = json.loads(text)
    bad_fuel["entities"][0]["fuel_pct"] = -3.0
    bad = {
        DropReason.MALFORMED_JSON: b"\x00garbage{{{",
        DropReason.TRUNCATED: text[: len(text) // 2],
        DropReason.OVERSIZED: b" " * 5000 + text,
        DropReason.NAN: nan,
        DropReason.NON_UTF8: b'{"scenario_id": "\xff\xfe"}',
        DropReason.SCHEMA_INVALID: json.dumps(bad_fuel).encode(),
        DropReason.VERSION: text.replace(b'"schema_version":"1.1"', b'"schema_version":"0.9"'),
    }
    with (
        ManifestReceiver(port=0, max_bytes=4096) as rx,
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw,
    ):
        n = 0
        for k, payload in enumerate(bad.values()):
            raw.sendto(payload, rx.address)
            raw.sendto(good.model_copy(update={"tick": k}).to_json_bytes(), rx.address)
            n += 2
            if k == 3:  # poll in the middle as a kernel loop would
                assert all(isinstance(m, ScenarioManifest) for m in rx.poll())
        raw.sendto(b"", rx.address)  # an empty datagram is malformed too
        n += 1
        _settle(rx, n)
        assert rx.stats.accepted == len(bad)
        for reason in bad:
            expected = 2 if reason is DropReason.MALFORMED_JSON else 1
            assert rx.stats.dropped[reason.value] == expected, (reason, rx.stats.last_error)
        assert rx.stats.dropped_total == len(bad) + 1
        assert "fuel_pct" in rx.stats.last_error["schema_invalid"]


def test_valid_manifests_arrive_in_order_between_bad_ones():
    with ManifestReceiver(port=0) as rx, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
        good = example_manifest(3)
        for k in range(20):
            raw.sendto(b"{broken", rx.address)
            raw.sendto(good.model_copy(update={"tick": k}).to_json_bytes(), rx.address)
        got = _settle(rx, 40)
        assert [m.tick for m in got] == list(range(20))
        assert rx.stats.dropped["malformed_json"] == 20


def test_telemetry_and_command_bridges_round_trip():
    msgs = example_messages()
    with TelemetryReceiver(port=0) as trx, SutCommandReceiver(port=0) as crx:
        with TelemetrySender(trx.address) as ts, SutCommandSender(crx.address) as cs:
            ts.send(msgs["telemetry_packet"])
            for key in ("sut_command_tracks", "sut_command_speed_yaw", "sut_command_waypoint"):
                cs.send(msgs[key])
            with pytest.raises(IcdError, match="sends SutCommand only"):
                cs.send(msgs["telemetry_packet"])
        (packet,) = _drain(trx, 1)
        assert packet == msgs["telemetry_packet"]
        assert packet.entities[1].immobilised is True
        cmds = _drain(crx, 3)
        assert [c.mode for c in cmds] == ["tracks", "speed_yaw", "waypoint"]
        assert cmds[2].request_resupply is True
        # A manifest sent to the telemetry port is schema-invalid there, not a crash.
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
            raw.sendto(example_manifest(1).to_json_bytes(), trx.address)
        _settle(trx, 2)
        assert trx.stats.dropped["schema_invalid"] == 1


def test_receivers_default_to_the_documented_loopback_ports():
    assert TelemetryReceiver.__init__.__defaults__[:2] == ("127.0.0.1", 3001)
    assert SutCommandReceiver.__init__.__defaults__[:2] == ("127.0.0.1", 3002)
    assert ManifestReceiver.__init__.__defaults__[:2] == ("127.0.0.1", 3000)
    with ManifestReceiver(port=0) as rx:
        assert rx.address[0] == "127.0.0.1"


def test_parse_target_forms():
    assert parse_target("10.0.0.2:4000") == ("10.0.0.2", 4000)
    assert parse_target("[::1]:3000") == ("::1", 3000)
    assert parse_target(3005) == ("127.0.0.1", 3005)
    assert parse_target(("localhost", 1)) == ("localhost", 1)
    for bad in ("nohost", "host:99999", "host:port"):
        with pytest.raises(IcdError):
            parse_target(bad)


def test_binding_a_busy_port_is_a_clear_error(manifest_rx):
    with pytest.raises(IcdError, match="cannot bind UDP"):
        ManifestReceiver(port=manifest_rx.address[1])
