"""The C++ core against the Python ICD: a live loopback stream into mjtestbed_mirror, and the
core's validator against pydantic's on the same bytes.

Real parts only: the mirror is the CMake-built executable, the stream is the ICD's
ManifestPublisher over 127.0.0.1, telemetry comes back to a real TelemetryReceiver.
"""

from __future__ import annotations

import copy
import json
import math
import os
import selectors
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mjtestbed.icd import (
    EntityState,
    EnvironmentState,
    IcdParseError,
    ScenarioManifest,
    WorldBounds,
    parse_message,
    parse_telemetry,
)
from mjtestbed.icd import Event as IcdEvent
from mjtestbed.icd import SutCommand as IcdSutCommand
from mjtestbed.icd import TelemetryPacket as IcdTelemetryPacket
from mjtestbed.transport.udp import ManifestPublisher, ManifestReceiver, TelemetryReceiver

sys.path.insert(0, str(Path(__file__).resolve().parent))
from mirror_build import build_mirror

REPO = Path(__file__).resolve().parents[2]
CORE = REPO / "unreal_plugin" / "core"
BUILD = CORE / "build"
MIRROR = BUILD / "mjtestbed_mirror"
EXAMPLES = REPO / "bridge" / "examples"


@pytest.fixture(scope="module")
def mirror_bin() -> Path:
    """The mjtestbed_mirror executable (importable: tests/kernel use it too)."""
    return build_mirror()


# ------------------------------------------------------------------------------ live loopback

N_MANIFESTS = 60
RATE_HZ = 30.0
RADIUS_M = 20.0
OMEGA_RPS = 0.8  # rad/s around the circle
IDS = [f"vehicle-{i}" for i in range(4)] + ["depot-0"]


def _yaw_quat(yaw: float) -> tuple[float, float, float, float]:
    return (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))


def _manifest(tick: int) -> ScenarioManifest:
    """Four vehicles on circles (known chord error) and a static depot."""
    t = tick / RATE_HZ
    entities = []
    for i, ident in enumerate(IDS[:-1]):
        a = OMEGA_RPS * t + i * math.pi / 2
        entities.append(
            EntityState(
                id=ident,
                kind="TRACKED_VEHICLE",
                position_m=(100.0 * i + RADIUS_M * math.cos(a), RADIUS_M * math.sin(a), 5.0 + i),
                quat_wxyz=_yaw_quat(a + math.pi / 2),
                velocity_mps=(
                    -RADIUS_M * OMEGA_RPS * math.sin(a),
                    RADIUS_M * OMEGA_RPS * math.cos(a),
                    0.0,
                ),
                fuel_pct=100.0 - 0.5 * tick,
                slope_deg=3.0,
            )
        )
    entities.append(EntityState(id=IDS[-1], kind="SUPPLY_DEPOT", position_m=(-50.0, -50.0, 0.0)))
    return ScenarioManifest(
        scenario_id="loopback-test",
        tick=tick,
        sim_time_s=t,
        world_bounds=WorldBounds(
            x_min_m=-500.0,
            y_min_m=-500.0,
            x_max_m=500.0,
            y_max_m=500.0,
            z_min_m=-10.0,
            z_max_m=50.0,
        ),
        environment=EnvironmentState(
            time_of_day_h=15.0,
            visibility_m=3000.0,
            fog_density=0.2,
            sun_azimuth_deg=120.0,
            sun_elevation_deg=30.0,
            threat_level="ELEVATED",
        ),
        entities=entities,
    )


def _leave_one_out_max(manifests: list[ScenarioManifest]) -> float:
    """Max over entities and k of |lerp(p[k-1], p[k+1]) at t[k] - p[k]|, computed here."""
    worst = 0.0
    for j in range(len(IDS)):
        p = np.array([m.entities[j].position_m for m in manifests], dtype=np.float64)
        t = np.array([m.sim_time_s for m in manifests], dtype=np.float64)
        u = (t[1:-1] - t[:-2]) / (t[2:] - t[:-2])
        pred = p[:-2] + (p[2:] - p[:-2]) * u[:, None]
        worst = max(worst, float(np.max(np.linalg.norm(pred - p[1:-1], axis=1))))
    return worst


def _read_listening_port(proc: subprocess.Popen[str]) -> int:
    sel = selectors.DefaultSelector()
    sel.register(proc.stderr, selectors.EVENT_READ)  # type: ignore[arg-type]
    assert sel.select(timeout=10.0), "mjtestbed_mirror did not report its port"
    line = proc.stderr.readline()  # type: ignore[union-attr]
    sel.close()
    return int(json.loads(line)["listening"]["port"])


def _bad_datagrams(good: bytes) -> list[bytes]:
    text = good.decode()
    return [
        b"not json at all",
        good[: len(good) // 2],  # truncated
        text.replace('"fuel_pct":100.0', '"fuel_pct":NaN', 1).encode(),
        text.replace('"schema_version":"1.1"', '"schema_version":"0.9"', 1).encode(),
        text.replace('"fuel_pct":100.0', '"fuel_pct":-3.0', 1).encode(),
        b"\xff\xfe" + good[2:],
    ]


def test_mirror_follows_a_live_stream_and_sends_telemetry_back(mirror_bin: Path) -> None:
    manifests = [_manifest(k) for k in range(N_MANIFESTS)]
    bad = _bad_datagrams(manifests[0].to_json_bytes())
    expected_reasons: dict[str, int] = {}
    for data in bad:
        with pytest.raises(IcdParseError) as info:
            parse_message(ScenarioManifest, data)
        expected_reasons[info.value.reason.value] = (
            expected_reasons.get(info.value.reason.value, 0) + 1
        )

    with TelemetryReceiver(port=0) as telemetry:
        proc = subprocess.Popen(
            [
                str(mirror_bin),
                "--port",
                "0",
                "--count",
                str(N_MANIFESTS),
                "--duration",
                "30",
                "--telemetry-to",
                f"127.0.0.1:{telemetry.address[1]}",
                "--delay-ms",
                "100",
                "--json",
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            port = _read_listening_port(proc)
            raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            with ManifestPublisher(("127.0.0.1", port), rate_hz=RATE_HZ) as pub:
                for k, m in enumerate(manifests):
                    pub.publish(m)
                    if k in (5, 10, 15, 20, 25, 30):  # garbage among the good packets
                        raw.sendto(bad[(k // 5) - 1], ("127.0.0.1", port))
            raw.close()
            out, err = proc.communicate(timeout=30)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
        assert proc.returncode == 0, err
        packets = []
        for _ in range(50):
            packets += telemetry.poll()
            if len(packets) >= N_MANIFESTS:
                break
            telemetry.wait(0.1)
        dropped = dict(telemetry.stats.dropped)

    summary = json.loads(out)
    assert summary["manifests_received"] == N_MANIFESTS
    assert summary["scenario_id"] == "loopback-test"
    assert (summary["first_tick"], summary["last_tick"], summary["ticks_missing"]) == (
        0,
        N_MANIFESTS - 1,
        0,
    )
    assert summary["invalid_packets"] == len(bad)
    assert summary["invalid_by_reason"] == expected_reasons
    assert summary["entities"] == len(IDS)

    # Poses: the buffer sampled at the newest tick gives back what was sent, bit for bit.
    last = manifests[-1]
    for e in last.entities:
        pose = summary["poses"][e.id]
        assert pose["tick"] == last.tick
        assert pose["samples"] == N_MANIFESTS
        assert pose["raw_position_m"] == list(e.position_m)
        assert pose["position_m"] == pytest.approx(list(e.position_m), abs=1e-12)
        q = np.array(e.quat_wxyz) / np.linalg.norm(e.quat_wxyz)
        assert pose["quat_wxyz"] == pytest.approx(list(q), abs=1e-12)
        x, y, z = e.position_m
        assert pose["position_ue_cm"] == pytest.approx([100 * x, -100 * y, 100 * z], abs=1e-9)
        # UE FQuat (X, Y, Z, W) = (-x, y, -z, w) of the ENU quaternion.
        assert pose["quat_ue_xyzw"] == pytest.approx([-q[1], q[2], -q[3], q[0]], abs=1e-12)
        assert pose["fuel_pct"] == e.fuel_pct

    # Interpolation error against the raw samples, recomputed here from what was sent.
    interp = summary["interpolation"]
    expected_loo = _leave_one_out_max(manifests)
    assert interp["leave_one_out_samples"] == len(IDS) * (N_MANIFESTS - 2)
    assert interp["leave_one_out_max_m"] == pytest.approx(expected_loo, rel=1e-9, abs=1e-12)
    # Chord error of the circle: r (1 - cos(w dt)), the known value.
    sagitta = RADIUS_M * (1 - math.cos(OMEGA_RPS / RATE_HZ))
    assert interp["leave_one_out_max_m"] == pytest.approx(sagitta, rel=1e-6)
    assert interp["sample_reproduction_max_m"] < 1e-12
    assert interp["render_frames"] > 0
    assert interp["render_modes"].get("interpolated", 0) > 0

    # Environment as the actor subsystem would apply it.
    env = summary["environment"]
    assert env["fog_density"] == 0.2
    assert env["sun_light_rotator_pyr_deg"] == pytest.approx([-30.0, -150.0, 0.0])

    # Telemetry back on the 3001-style channel: one valid packet per manifest.
    assert dropped == {}
    assert summary["telemetry"] == {
        "target": summary["telemetry"]["target"],
        "sent": N_MANIFESTS,
        "errors": 0,
    }
    assert len(packets) == N_MANIFESTS
    by_tick = {m.tick: m for m in manifests}
    for p in packets:
        assert isinstance(p, IcdTelemetryPacket)
        assert p.source.value == "CHAOS" and p.scenario_id == "loopback-test"
        sent = by_tick[p.tick]
        assert p.sim_time_s == sent.sim_time_s
        vehicles = [e for e in sent.entities if e.kind.value == "TRACKED_VEHICLE"]
        assert [t.entity_id for t in p.entities] == [e.id for e in vehicles]
        for t, e in zip(p.entities, vehicles, strict=True):
            assert t.position_m == e.position_m
            assert t.velocity_mps == e.velocity_mps
            assert t.speed_mps == pytest.approx(math.hypot(*e.velocity_mps[:2]), rel=1e-12)
            assert t.slope_deg == 3.0
            assert t.pitch_deg == pytest.approx(0.0, abs=1e-9)
        # The same bytes re-parsed by the strict parser (what the kernel's receiver does).
        assert parse_telemetry(p.to_json_bytes()) == p


def test_mirror_follows_a_live_sil_session(mirror_bin: Path, tmp_path: Path) -> None:
    """`mjtestbed sil` streams to the mirror and to a Python receiver; both see the same."""
    proc = subprocess.Popen(
        [str(mirror_bin), "--port", "0", "--duration", "90", "--idle-timeout", "1.5", "--json"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        port = _read_listening_port(proc)
        with ManifestReceiver(port=0) as python_side:
            sil = subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "mjtestbed",
                    "sil",
                    "--physics",
                    "kinematic",
                    "--rate",
                    "30",
                    "--duration",
                    "2",
                    "--entities",
                    "5",
                    "--manifest-to",
                    f"127.0.0.1:{port}",
                    "--manifest-to",
                    f"127.0.0.1:{python_side.address[1]}",
                    "--telemetry-port",
                    "0",
                    "--command-port",
                    "0",
                    "--json",
                ],
                capture_output=True,
                text=True,
                timeout=120,
                env={**os.environ, "MUJOCO_GL": "disable"},
                cwd=tmp_path,
            )
            assert sil.returncode == 0, sil.stdout[-2000:] + sil.stderr[-2000:]
            received = python_side.poll()
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    stats = json.loads(sil.stdout.strip().splitlines()[-1])
    summary = json.loads(out)
    # manifests_sent counts manifests: one per tick to each of the two targets.
    assert stats["manifests_sent"] == 2 * len(received)
    assert summary["manifests_received"] == len(received) > 0
    assert summary["invalid_packets"] == 0, summary["first_invalid_error"]
    assert summary["ticks_missing"] == 0
    assert summary["entities"] == stats["entities"] == len(received[-1].entities)
    assert summary["scenario_id"] == received[-1].scenario_id
    last = received[-1]
    for e in last.entities:
        pose = summary["poses"][e.id]
        assert pose["tick"] == last.tick
        assert pose["raw_position_m"] == list(e.position_m)
        assert pose["position_m"] == pytest.approx(list(e.position_m), abs=1e-9)
        assert pose["fuel_pct"] == e.fuel_pct
        assert pose["status"] == e.status.value
    env = summary["environment"]
    assert env["fog_density"] == last.environment.fog_density
    assert env["sun_azimuth_deg"] == last.environment.sun_azimuth_deg


# ------------------------------------------------------------------ validator agreement


def _mutations(doc: dict) -> list[bytes]:
    """Schema-breaking and schema-keeping edits of a valid message, as wire bytes."""
    out: list[bytes] = []
    numbers = [
        -1.0,
        -1e-9,
        0,
        0.0,
        1.0,
        1.5,
        23.99,
        24.0,
        90.0,
        90.5,
        100.0,
        100.01,
        359.9,
        360.0,
        -90.5,
        -180.5,
        1e6,
        2**53 + 1,
    ]
    others: list[object] = [None, "x", "", "a b", "Z" * 65, True, False, [], {}, [1.0, 2.0]]

    def walk(node: object, setter_paths: list[tuple[object, object]]) -> None:
        if isinstance(node, dict):
            for key in list(node):
                setter_paths.append((node, key))
                walk(node[key], setter_paths)
        elif isinstance(node, list):
            for i in range(min(len(node), 4)):
                setter_paths.append((node, i))
                walk(node[i], setter_paths)

    def variants(value: object) -> list[object]:
        vs = list(others)
        if isinstance(value, bool):
            vs += [0, 1]
        elif isinstance(value, int | float):
            vs += [*numbers, float(value), -value, value * 2]
        elif isinstance(value, str):
            vs += [value.lower(), value + "_X", "NOT_A_MEMBER"]
        elif isinstance(value, list):
            vs += [value[:-1], [*value, 0.0], [str(v) for v in value]]
        return vs

    paths: list[tuple[object, object]] = []
    walk(doc, paths)
    for idx in range(len(paths)):
        for v in variants(_resolve(doc, paths, idx)):
            d = copy.deepcopy(doc)
            p2: list[tuple[object, object]] = []
            walk(d, p2)
            container, key = p2[idx]
            container[key] = v  # type: ignore[index]
            out.append(json.dumps(d, separators=(",", ":")).encode())
        d = copy.deepcopy(doc)
        p2 = []
        walk(d, p2)
        container, key = p2[idx]
        if isinstance(container, dict):
            del container[key]
            out.append(json.dumps(d, separators=(",", ":")).encode())
            d = copy.deepcopy(doc)
            p2 = []
            walk(d, p2)
            p2[idx][0]["zz_extra"] = 1  # type: ignore[index]
            out.append(json.dumps(d, separators=(",", ":")).encode())
        if isinstance(_resolve(doc, paths, idx), float):
            for token in ("NaN", "Infinity", "-Infinity", "1e999"):
                d = copy.deepcopy(doc)
                p2 = []
                walk(d, p2)
                container, key = p2[idx]
                container[key] = "@@NUM@@"  # type: ignore[index]
                out.append(
                    json.dumps(d, separators=(",", ":")).replace('"@@NUM@@"', token).encode()
                )
    good = json.dumps(doc, separators=(",", ":")).encode()
    out += [good, good[:-1], good[: len(good) // 3], b"", b"[]", b"null", b'"str"', b"{}"]
    out += [good.replace(b'"1.1"', b'"1.2"', 1), good.replace(b'"1.1"', b'"1.0"', 1)]
    out += [b"\xc3" + good, good + b" x"]
    out += [good.replace(b"{", b'{"tick":1,', 1)]  # repeated key
    return [m for m in out if b"\n" not in m]


def _resolve(doc: dict, paths: list[tuple[object, object]], idx: int) -> object:
    container, key = paths[idx]
    return container[key]  # type: ignore[index]


@pytest.mark.parametrize(
    ("example", "message_type", "cli_type"),
    [
        ("scenario_manifest.json", ScenarioManifest, "manifest"),
        ("telemetry_packet.json", IcdTelemetryPacket, "telemetry"),
        ("sut_command_speed_yaw.json", IcdSutCommand, "command"),
        ("sut_command_waypoint.json", IcdSutCommand, "command"),
        ("event.json", IcdEvent, "event"),
    ],
)
def test_core_validator_agrees_with_pydantic(
    mirror_bin: Path, example: str, message_type: type, cli_type: str
) -> None:
    doc = json.loads((EXAMPLES / example).read_text())
    if "entities" in doc:
        doc["entities"] = doc["entities"][:2]
    messages = _mutations(doc)
    expected = []
    for data in messages:
        try:
            parse_message(message_type, data)
            expected.append("ok")
        except IcdParseError as exc:
            expected.append(exc.reason.value)
    proc = subprocess.run(
        [str(mirror_bin), "validate", "--type", cli_type, "--lines"],
        input=b"\n".join(messages) + b"\n",
        capture_output=True,
        timeout=60,
    )
    verdicts = [json.loads(line) for line in proc.stdout.decode().splitlines()]
    assert len(verdicts) == len(messages)
    got = [v["reason"] or "ok" for v in verdicts]
    mismatches = [
        (messages[i][:160], expected[i], got[i], verdicts[i]["error"])
        for i in range(len(messages))
        if expected[i] != got[i]
    ]
    assert not mismatches, f"{len(mismatches)} of {len(messages)} differ, e.g. {mismatches[:5]}"
    # The mutations exercise both sides: plenty valid, plenty refused, several reasons.
    assert expected.count("ok") >= 5
    assert len(set(expected)) >= 4


def test_every_bridge_example_validates_in_the_core(mirror_bin: Path) -> None:
    files = sorted(EXAMPLES.glob("*.json"))
    assert files
    proc = subprocess.run(
        [str(mirror_bin), "validate", *map(str, files)], capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    verdicts = [json.loads(line) for line in proc.stdout.splitlines()]
    assert [v["ok"] for v in verdicts] == [True] * len(files)


def test_mirror_rejects_bad_options(mirror_bin: Path) -> None:
    proc = subprocess.run(
        [str(mirror_bin), "--port", "70000"], capture_output=True, text=True, timeout=10
    )
    assert proc.returncode == 2
    assert "--port" in proc.stderr
    proc = subprocess.run(
        [str(mirror_bin), "validate", "--type", "nonsense", "x.json"],
        capture_output=True,
        text=True,
        timeout=10,
    )
    assert proc.returncode == 2 and "--type" in proc.stderr
