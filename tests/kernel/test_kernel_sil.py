"""A live SIL session over real sockets: MuJoCo runner → UDP telemetry → kernel → UDP manifests."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

from mjtestbed.enums import EventTopic, ThreatLevel
from mjtestbed.icd import Event, EventPayload
from mjtestbed.transport.events import EventInjector
from mjtestbed.transport.udp import ManifestReceiver, SutCommandSender


def test_sil_session_streams_manifests_and_applies_an_injected_threat(tmp_path):
    listener = ManifestReceiver("127.0.0.1", 0)
    port = listener.address[1]
    injector = EventInjector("tcp://127.0.0.1:*")
    env = dict(os.environ, MUJOCO_GL="disable")
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "mjtestbed",
            "sil",
            "--duration",
            "4",
            "--rate",
            "20",
            "--entities",
            "5",
            "--telemetry-port",
            "0",
            "--command-port",
            "0",
            "--manifest-to",
            f"127.0.0.1:{port}",
            "--events",
            injector.endpoint,
            "--json",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    manifests = []
    try:
        assert injector.wait_for_subscribers(1, timeout_s=60.0) == 1
        # Wait for the stream to start, then inject the threat.
        deadline = time.monotonic() + 60.0
        while not manifests and time.monotonic() < deadline:
            listener.wait(0.2)
            manifests.extend(listener.poll())
        assert manifests, "no manifest arrived"
        injector.publish(
            Event(
                scenario_id="supply-run",
                tick=0,
                sim_time_s=0.0,
                event_id=0,
                topic=EventTopic.THREAT_VECTOR,
                event_type="POPUP_THREAT",
                payload=EventPayload(note="smoke test"),
            )
        )
        while proc.poll() is None:
            listener.wait(0.2)
            manifests.extend(listener.poll())
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        injector.close()
    manifests.extend(listener.poll())
    listener.close()
    assert proc.returncode == 0, err
    stats = json.loads(out.strip().splitlines()[-1])
    levels = [m.environment.threat_level for m in manifests]
    assert levels[0] is ThreatLevel.LOW
    assert ThreatLevel.HIGH in levels
    first_high = levels.index(ThreatLevel.HIGH)
    assert all(lv is ThreatLevel.HIGH for lv in levels[first_high:])
    assert all(len(m.entities) == 6 for m in manifests)  # 5 vehicles + the goal marker
    assert stats["ticks"] == 80
    assert stats["events_applied"] == 1
    assert stats["telemetry_packets"] > 0
    assert listener.stats.dropped_total == 0
    assert sum(stats["dropped"]["telemetry"].values()) == 0
    ticks = [m.tick for m in manifests]
    assert ticks == sorted(ticks)
    # The lead moved under physics telemetry (MuJoCo runner → UDP → kernel).
    lead = [next(e for e in m.entities if e.id == "vehicle-0") for m in manifests]
    dx = lead[-1].position_m[0] - lead[0].position_m[0]
    dy = lead[-1].position_m[1] - lead[0].position_m[1]
    assert (dx * dx + dy * dy) ** 0.5 > 2.0


def _free_udp_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_sil_external_sut_commands_override_the_builtin_planner():
    from mjtestbed.icd import SutCommand

    listener = ManifestReceiver("127.0.0.1", 0)
    cmd_port = _free_udp_port()
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "mjtestbed",
            "sil",
            "--duration",
            "3",
            "--rate",
            "20",
            "--physics",
            "kinematic",
            "--telemetry-port",
            "0",
            "--command-port",
            str(cmd_port),
            "--manifest-to",
            f"127.0.0.1:{listener.address[1]}",
            "--json",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    sender = SutCommandSender(("127.0.0.1", cmd_port))
    manifests = []
    k = 0
    try:
        while proc.poll() is None:
            # An external SUT that holds the lead still (the built-in greedy would drive).
            sender.send(
                SutCommand(
                    scenario_id="ext-sut",
                    tick=k,
                    sim_time_s=k * 0.05,
                    entity_id="vehicle-0",
                    speed_mps=0.0,
                    yaw_rate_rps=0.0,
                )
            )
            k += 1
            listener.wait(0.05)
            manifests.extend(listener.poll())
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        sender.close()
    manifests.extend(listener.poll())
    listener.close()
    assert proc.returncode == 0, err
    stats = json.loads(out.strip().splitlines()[-1])
    assert stats["external_commands"] > 0
    assert stats["ticks"] == 60
    assert sum(stats["dropped"]["commands"].values()) == 0
    late = [m for m in manifests if m.tick > 20]
    assert late
    speeds = [next(e for e in m.entities if e.id == "vehicle-0").speed_mps for m in late]
    assert max(speeds) < 0.05
