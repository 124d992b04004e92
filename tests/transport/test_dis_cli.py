"""The DIS command line as real processes: ``mjtestbed dis listen``, ``mjtestbed sil --dis-*``."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time

import numpy as np
import pytest
from dis_helpers import manifest, vehicle

from mjtestbed.icd import EntityKind
from mjtestbed.terrain.geo import GeoReference
from mjtestbed.transport.dis import DisReceiver, DisSettings, EntityStateSender
from mjtestbed.transport.dis_pdu import (
    APPEARANCE_DEACTIVATED,
    DisEntityType,
    EntityStateRecord,
    encode_detonation,
)
from mjtestbed.transport.udp import ManifestReceiver

ENV = dict(os.environ, MUJOCO_GL="disable")


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run_cli(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "mjtestbed", *args],
        capture_output=True, text=True, env=ENV, timeout=timeout,
    )  # fmt: skip


def test_dis_listen_summarises_entities_detonations_and_drops():
    port = free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "mjtestbed", "dis", "listen", "--port", str(port), "--count", "3",
         "--duration", "30", "--json"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV,
    )  # fmt: skip
    assert proc.stderr is not None
    assert "listening for DIS on UDP" in proc.stderr.readline()
    geo = GeoReference.at(45.0, 7.0, 100.0)
    sender = EntityStateSender(DisSettings(exercise=5, site=3, application=4), geo, [port])
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        tx.sendto(b"\x07\x05\x01garbage", ("127.0.0.1", port))
        sender.update(manifest(0, [vehicle("alpha", (0, 0, 0)), vehicle("bravo", (100, 0, 0))]))
        where = geo.world_to_ecef(np.array([50.0, 0.0, 0.0]))
        tx.sendto(
            encode_detonation(exercise=5, firing=(3, 4, 9), location_ecef_m=where,
                              munition_type=DisEntityType(kind=2, domain=9, category=2)),
            ("127.0.0.1", port),
        )  # fmt: skip
        out, err = proc.communicate(timeout=60)
    finally:
        sender.close()
        tx.close()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    summary = json.loads(out)
    assert summary["datagrams"] == 4
    assert summary["pdus"] == {"detonation": 1, "entity_state": 2}
    assert summary["dropped"] == {"truncated": 1}
    alpha, bravo = summary["entities"]
    assert (alpha["entity"], alpha["marking"], bravo["marking"]) == ("3:4:1", "alpha", "bravo")
    assert (alpha["lat_deg"], alpha["lon_deg"], alpha["alt_m"]) == pytest.approx((45, 7, 100))
    assert alpha["entity_type"] == "1.1.225.9.0.0.0"
    (det,) = summary["detonations"]
    assert det["firing"] == "3:4:9" and det["munition_type"] == "2.9.225.2.0.0.0"


@pytest.mark.slow
def test_sil_session_joins_a_dis_exercise():
    manifests_rx = ManifestReceiver("127.0.0.1", 0)
    dis_rx = DisReceiver("127.0.0.1", 0)
    listen_port = free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "mjtestbed", "sil", "--physics", "kinematic", "--duration", "2.5",
         "--rate", "20", "--telemetry-port", "0", "--command-port", "0",
         "--manifest-to", f"127.0.0.1:{manifests_rx.address[1]}",
         "--dis-to", f"127.0.0.1:{dis_rx.address[1]}",
         "--dis-listen", f"127.0.0.1:{listen_port}", "--dis-exercise", "2", "--dis-site", "5",
         "--dis-app", "6", "--json"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV,
    )  # fmt: skip
    geo = GeoReference.at(0.0, 0.0, 0.0)  # the shipped config's default origin
    foreign = EntityStateSender(DisSettings(exercise=2, site=9, application=9), geo, [listen_port])
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    manifests, ours = [], []
    detonated = False
    try:
        deadline = time.monotonic() + 90.0
        k = 0
        while proc.poll() is None and time.monotonic() < deadline:
            k += 1
            foreign.update(manifest(k, [vehicle("red-1", (80.0, 80.0, 170.0))], dt_s=5.0))
            manifests_rx.wait(0.2)
            manifests.extend(manifests_rx.poll())
            ours.extend(r for r in dis_rx.poll() if isinstance(r, EntityStateRecord))
            if (
                manifests
                and not detonated
                and any(e.kind is EntityKind.FOREIGN_ENTITY for e in manifests[-1].entities)
            ):
                lead = np.array(manifests[-1].entities[0].position_m)
                tx.sendto(
                    encode_detonation(exercise=2, firing=(9, 9, 1),
                                      location_ecef_m=geo.world_to_ecef(lead + 10.0),
                                      munition_type=DisEntityType(kind=2, domain=9)),
                    ("127.0.0.1", listen_port),
                )  # fmt: skip
                detonated = True
        out, err = proc.communicate(timeout=30)
        time.sleep(0.2)
        manifests.extend(manifests_rx.poll())
        ours.extend(r for r in dis_rx.poll() if isinstance(r, EntityStateRecord))
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        foreign.close()
        tx.close()
        manifests_rx.close()
        dis_rx.close()
    assert proc.returncode == 0, err
    stats = json.loads(out)
    # the exercise's entity is in our manifests, georeferenced
    with_foreign = [m for m in manifests if any(e.id == "dis-9-9-1" for e in m.entities)]
    assert with_foreign and all(m.geo_origin is not None for m in manifests)
    red = next(e for e in with_foreign[-1].entities if e.id == "dis-9-9-1")
    assert red.kind is EntityKind.FOREIGN_ENTITY
    np.testing.assert_allclose(red.position_m, (80.0, 80.0, 170.0), atol=1e-3)
    # its detonation near our lead raised the threat through the TriggerManager
    assert detonated and stats["threat_level"] == "HIGH"
    assert stats["dis"]["detonations"]["threat"] == 1
    # our vehicle went out as Entity State PDUs of exercise 2, site 5, application 6
    assert {(r.exercise, r.site, r.application, r.marking) for r in ours} == {
        (2, 5, 6, "vehicle-0")
    }
    assert ours[-1].appearance & APPEARANCE_DEACTIVATED  # the session said goodbye
    sent = stats["dis"]["sent"]
    assert sent["pdus_sent"] == len(ours)
    assert sent["entity_ticks"] == stats["ticks"] + 1 and sent["saved"] > 0


def test_sil_dis_flags_are_checked_before_the_session_starts():
    r = run_cli("sil", "--dis-exercise", "4")
    assert r.returncode == 2
    assert "--dis-exercise need --dis-to or --dis-listen" in r.stderr
    assert "Traceback" not in r.stderr
    r = run_cli("sil", "--dis-to", "127.0.0.1:9", "--dis-site", "0")
    assert r.returncode == 2
    assert "--dis-site=0" in r.stderr and "greater than or equal to 1" in r.stderr
    assert "Traceback" not in r.stderr
    r = run_cli("sil", "--dis-to", "127.0.0.1:3000")  # the default manifest target
    assert r.returncode == 2 and "is also a --manifest-to target" in r.stderr
