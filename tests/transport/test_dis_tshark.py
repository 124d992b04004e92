"""Peer judges: Wireshark's DIS dissector (tshark) decodes our Entity State PDUs captured on
loopback with the fields we meant, and opendis parses the same datagrams back."""

from __future__ import annotations

import math
import select
import shutil
import socket
import struct
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from dis_helpers import manifest, vehicle
from opendis.PduFactory import createPdu

from mjtestbed.terrain.geo import GeoReference
from mjtestbed.transport.dis import DisSettings, EntityStateSender
from mjtestbed.transport.dis_pdu import matrix_from_dis_euler, quat_to_matrix

TSHARK = shutil.which("tshark")
pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        TSHARK is None,
        reason="tshark is not installed (`make deps-debian` installs Debian's tshark)",
    ),
]

FIELDS = (
    "dis.proto_ver",
    "dis.exer_id",
    "dis.pdu_type",
    "dis.pdu_length",
    "dis.entity_id_site",
    "dis.entity_id_application",
    "dis.entity_id_entity",
    "dis.force_id",
    "dis.entityKind",
    "dis.entityDomain",
    "dis.country",
    "dis.category.land",
    "dis.subcategory",
    "dis.entity_location.x",
    "dis.entity_location.y",
    "dis.entity_location.z",
    "dis.entity_orientation.psi",
    "dis.entity_orientation.theta",
    "dis.entity_orientation.phi",
    "dis.entity_linear_velocity.x",
    "dis.entity_linear_velocity.y",
    "dis.entity_linear_velocity.z",
    "dis.entity_marking",
    "dis.appearance.landform.mobility",
    "dis.appearance.landform.damage",
)


def _live_capture(port: int, n_packets: int, out: Path) -> subprocess.Popen | None:
    """Start ``tshark -i lo`` on the port; None when this machine does not let it capture."""
    proc = subprocess.Popen(
        [TSHARK, "-i", "lo", "-f", f"udp port {port}", "-c", str(n_packets), "-a", "duration:30",
         "-w", str(out)],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    assert proc.stderr is not None
    deadline = time.monotonic() + 20.0
    while time.monotonic() < deadline:
        ready, _, _ = select.select([proc.stderr], [], [], 0.5)
        if ready:
            line = proc.stderr.readline()
            if "Capturing on" in line:
                time.sleep(0.3)  # the capture filter is in place once this is printed
                return proc
            if not line and proc.poll() is not None:
                return None  # e.g. no permission to capture: fall back to a written pcap
    proc.kill()
    proc.wait()
    return None


def _write_pcap(path: Path, port: int, datagrams: list[bytes]) -> None:
    """A raw-IPv4 pcap of the datagrams as they crossed loopback (UDP 127.0.0.1 -> port)."""
    out = [struct.pack("<IHHiIII", 0xA1B2C3D4, 2, 4, 0, 0, 65535, 101)]  # LINKTYPE_RAW
    for data in datagrams:
        udp = struct.pack(">HHHH", 40000, port, 8 + len(data), 0) + data
        lo = socket.inet_aton("127.0.0.1")
        ip = bytearray(
            struct.pack(">BBHHHBBH4s4s", 0x45, 0, 20 + len(udp), 0, 0, 64, 17, 0, lo, lo)
        )
        csum = sum(struct.unpack(">10H", ip))
        csum = (csum & 0xFFFF) + (csum >> 16)
        struct.pack_into(">H", ip, 10, ~((csum & 0xFFFF) + (csum >> 16)) & 0xFFFF)
        pkt = bytes(ip) + udp
        out.append(struct.pack("<IIII", 0, 0, len(pkt), len(pkt)) + pkt)
    path.write_bytes(b"".join(out))


@pytest.mark.parametrize("capture_mode", ["live", "written"])
def test_wireshark_decodes_our_entity_state_pdus_and_opendis_parses_them(tmp_path, capture_mode):
    """``live``: tshark captures loopback (root or CAP_NET_RAW); ``written``: we write the pcap
    of what the socket received, for machines where capturing is not permitted."""
    geo = GeoReference.at(45.0, 7.0, 150.0)
    settings = DisSettings(exercise=3, site=11, application=22)
    entities = [
        vehicle("vehicle-0", (120.25, -340.5, 61.75), (2.0, 3.0, 0.1), yaw_deg=63.0,
                pitch_up_deg=8.0),
        vehicle("vehicle-1", (-1500.0, 2200.0, 12.0), status="DISABLED", yaw_deg=-120.0),
        vehicle("truck-7", (900.0, 40.0, 230.0), (0.0, -8.0, 0.0), kind="WHEELED_VEHICLE",
                yaw_deg=-90.0),
    ]  # fmt: skip
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    port = rx.getsockname()[1]
    pcap = tmp_path / "dis.pcap"
    capture = _live_capture(port, len(entities), pcap) if capture_mode == "live" else None
    if capture_mode == "live" and capture is None:
        rx.close()
        pytest.skip("tshark cannot capture on lo here (needs root or CAP_NET_RAW)")
    sender = EntityStateSender(settings, geo, [f"127.0.0.1:{port}"])
    try:
        assert sender.update(manifest(0, entities)) == len(entities)
        datagrams = []
        rx.settimeout(5.0)
        for _ in entities:
            datagrams.append(rx.recv(65535))
    finally:
        sender.close()
        rx.close()
    if capture is not None:
        _, err = capture.communicate(timeout=30)
        assert capture.returncode == 0, err
    else:
        _write_pcap(pcap, port, datagrams)
    cmd = [TSHARK, "-r", str(pcap), "-d", f"udp.port=={port},dis", "-T", "fields",
           "-E", "separator=|", "-E", "occurrence=f"]  # fmt: skip
    for f in FIELDS:
        cmd += ["-e", f]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=60, check=True)
    rows = [dict(zip(FIELDS, line.split("|"), strict=True)) for line in result.stdout.splitlines()]
    assert len(rows) == len(entities), result.stdout + result.stderr
    by_marking = {r["dis.entity_marking"]: r for r in rows}
    assert set(by_marking) == {e.id for e in entities}
    for n, e in enumerate(entities, start=1):
        r = by_marking[e.id]
        assert (r["dis.proto_ver"], r["dis.exer_id"], r["dis.pdu_type"], r["dis.pdu_length"]) == (
            "7", "3", "1", "144",
        )  # fmt: skip
        site_app_entity = tuple(
            int(r[f"dis.entity_id_{k}"]) for k in ("site", "application", "entity")
        )
        assert site_app_entity == (11, 22, n)
        category = "7" if e.kind.value == "WHEELED_VEHICLE" else "9"
        etype = [r[f"dis.{k}"] for k in ("entityKind", "entityDomain", "country", "category.land")]
        assert [*etype, r["dis.subcategory"]] == ["1", "1", "225", category, "0"]
        # location: tshark's ECEF, converted back, lands within 1 cm of our ENU position
        ecef = np.array([float(r[f"dis.entity_location.{c}"]) for c in "xyz"])
        assert np.linalg.norm(geo.ecef_to_world(ecef) - e.position_m) < 0.01
        # orientation: tshark's (psi, theta, phi) put our body axes where our quaternion does
        euler = [float(r[f"dis.entity_orientation.{a}"]) for a in ("psi", "theta", "phi")]
        want = geo.rotation_to_ecef(np.array(e.position_m)) @ quat_to_matrix(np.array(e.quat_wxyz))
        assert np.abs(matrix_from_dis_euler(*euler) - want).max() < 1e-4
        vel = np.array([float(r[f"dis.entity_linear_velocity.{c}"]) for c in "xyz"])
        assert np.allclose(geo.ecef_vector_to_world(e.position_m, vel), e.velocity_mps, atol=1e-3)
        disabled = e.status.value == "DISABLED"
        assert (r["dis.appearance.landform.mobility"], r["dis.appearance.landform.damage"]) == (
            ("1", "1") if disabled else ("0", "0")
        )
    # opendis parses the very same datagrams back to the same fields
    for data in datagrams:
        pdu = createPdu(data)
        r = by_marking[pdu.marking.charactersString()]
        loc = pdu.entityLocation
        assert [loc.x, loc.y, loc.z] == pytest.approx(
            [float(r[f"dis.entity_location.{c}"]) for c in "xyz"], abs=1e-6
        )
        o = pdu.entityOrientation
        assert [o.psi, o.theta, o.phi] == pytest.approx(
            [float(r[f"dis.entity_orientation.{a}"]) for a in ("psi", "theta", "phi")], abs=1e-5
        )
        assert pdu.entityID.entityID == int(r["dis.entity_id_entity"])
        assert math.isclose(pdu.length, 144)
