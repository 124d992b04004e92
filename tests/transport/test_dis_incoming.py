"""DIS in: foreign entities appear, are dead-reckoned and time out; detonations raise the threat;
10,000 fuzzed PDUs are counted and dropped while the bridge goes on."""

from __future__ import annotations

import math
import socket
import struct
import time

import numpy as np
import pytest
from dis_helpers import manifest, vehicle

from mjtestbed.enums import ThreatLevel
from mjtestbed.icd import EntityKind, ScenarioManifest
from mjtestbed.kernel.config import load_config
from mjtestbed.kernel.kernel import EnvironmentLogicKernel
from mjtestbed.terrain.geo import GeoReference, georeference_for
from mjtestbed.transport.dis import DisBridge, DisSettings, EntityStateSender
from mjtestbed.transport.dis_pdu import (
    APPEARANCE_DEACTIVATED,
    DisEntityType,
    decode_pdu,
    encode_detonation,
    encode_entity_state,
    split_datagram,
)

GEO = GeoReference.at(45.0, 7.0, 200.0)


class Clock:
    """A settable monotonic clock."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def foreign_pdu(
    position, velocity=(0.0, 0.0, 0.0), *, entity=1, site=7, app=9, exercise=1, appearance=0,
    dr=2, accel=(0.0, 0.0, 0.0), yaw_deg=30.0, geo=GEO,
) -> bytes:  # fmt: skip
    """An Entity State PDU of another simulation, at a world position of our map."""
    sender = EntityStateSender(DisSettings(site=site, application=app), geo)
    e = vehicle("tank-7", position=position, velocity=velocity, yaw_deg=yaw_deg)
    base = decode_pdu(sender.encode([(e, 0)], 0.0)[0])
    jac = geo.jacobian(np.asarray(position, float))
    return encode_entity_state(
        exercise=exercise, site=site, application=app, entity=entity, force_id=2,
        entity_type=DisEntityType(category=1), location_ecef_m=np.array(base.location_ecef_m),
        velocity_ecef_mps=np.array(base.velocity_ecef_mps), euler_rad=base.euler_rad,
        appearance=appearance, marking="T-72 #7", timestamp=0, dr_algorithm=dr,
        acceleration_mps2=tuple(jac @ np.asarray(accel, float)),
    )  # fmt: skip


def wait_for(bridge: DisBridge, n_pdus: int, timeout_s: float = 5.0) -> list:
    """Poll the bridge until its receiver has seen ``n_pdus`` PDUs; the events it made."""
    events = []
    deadline = time.monotonic() + timeout_s
    while sum(bridge.receiver.counts.pdus.values()) < n_pdus and time.monotonic() < deadline:
        bridge.receiver.wait(0.05)
        events.extend(bridge.events(1, "dis-test", 0.1))
    return events


@pytest.fixture
def bridge():
    clock = Clock()
    b = DisBridge(DisSettings(), GEO, listen="127.0.0.1:0", clock=clock)
    b.clock_ref = clock
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    b.send = lambda data: tx.sendto(data, b.receiver.address)
    yield b
    b.close()
    tx.close()


def foreign_of(m: ScenarioManifest):
    return [e for e in m.entities if e.kind is EntityKind.FOREIGN_ENTITY]


def test_foreign_entities_appear_are_dead_reckoned_and_time_out(bridge):
    clock = bridge.clock_ref
    bridge.send(foreign_pdu((100.0, -50.0, 320.0), (2.0, 1.0, 0.0)))
    wait_for(bridge, 1)
    ours = manifest(1, [vehicle(position=(0.0, 0.0, 300.0))])
    (fe,) = foreign_of(bridge.augment(ours))
    assert fe.id == "dis-7-9-1"
    np.testing.assert_allclose(fe.position_m, (100.0, -50.0, 320.0), atol=1e-3)
    np.testing.assert_allclose(fe.velocity_mps, (2.0, 1.0, 0.0), atol=1e-4)
    assert fe.heading_deg == pytest.approx(60.0, abs=1e-3)  # yaw 30° CCW from east
    aug = bridge.augment(ours)
    assert aug.geo_origin is not None and aug.geo_origin.lat_deg == pytest.approx(45.0)
    assert aug.entities[0] == ours.entities[0]  # ours untouched
    clock.t += 4.0  # dead-reckoned, DRM(F, P, W)
    (fe,) = foreign_of(bridge.augment(ours))
    np.testing.assert_allclose(fe.position_m, (108.0, -46.0, 320.0), atol=1e-3)
    clock.t += 8.5  # 12.5 s since heard: over the 12 s timeout
    bridge.events(2, "dis-test", 0.2)
    assert foreign_of(bridge.augment(ours)) == []
    assert bridge.foreign.counts["timed_out"] == 1


def test_accelerating_algorithm_and_deactivation(bridge):
    clock = bridge.clock_ref
    bridge.send(foreign_pdu((0.0, 0.0, 300.0), (1.0, 0.0, 0.0), dr=5, accel=(0.0, 2.0, 0.0)))
    bridge.send(foreign_pdu((500.0, 500.0, 300.0), entity=2))
    wait_for(bridge, 2)
    clock.t += 3.0
    fe = {e.id: e for e in foreign_of(bridge.augment(manifest(1, [])))}
    np.testing.assert_allclose(fe["dis-7-9-1"].position_m, (3.0, 9.0, 300.0), atol=1e-3)
    assert set(fe) == {"dis-7-9-1", "dis-7-9-2"}
    bridge.send(foreign_pdu((500.0, 500.0, 300.0), entity=2, appearance=APPEARANCE_DEACTIVATED))
    wait_for(bridge, 3)
    assert [e.id for e in foreign_of(bridge.augment(manifest(1, [])))] == ["dis-7-9-1"]
    assert bridge.foreign.counts["deactivated"] == 1


def test_other_exercises_our_own_echo_and_off_map_entities_stay_out(bridge):
    bridge.send(foreign_pdu((0.0, 0.0, 300.0), exercise=2))
    bridge.send(foreign_pdu((0.0, 0.0, 300.0), site=1, app=1))  # our own site and application
    bridge.send(foreign_pdu((90_000.0, 0.0, 300.0), entity=3))  # 90 km east: off our map
    wait_for(bridge, 3)
    assert bridge.receiver.counts.dropped == {"other_exercise": 1, "own": 1}
    assert foreign_of(bridge.augment(manifest(1, []))) == []
    assert bridge.foreign.counts["outside_map_now"] == 1


def test_a_detonation_near_a_vehicle_raises_a_popup_threat_through_the_trigger_manager():
    config = load_config(None).override({"backend": "kinematic"})
    clock = Clock()
    bridge_box: dict[str, DisBridge] = {}
    kernel = EnvironmentLogicKernel(
        config,
        3,
        event_source=lambda k: bridge_box["b"].events(k, config.scenario_id, k * config.dt_s),
    )
    geo = georeference_for(kernel.scenario.heightmap, config.terrain.geo)
    settings = DisSettings(detonation_radius_m=50.0)
    bridge = DisBridge(settings, geo, listen="127.0.0.1:0", clock=clock)
    bridge_box["b"] = bridge
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        first = kernel.reset()
        bridge.publish(first)
        lead = np.array(first.entities[0].position_m)
        munition = DisEntityType(kind=2, domain=9, category=2)
        far = geo.world_to_ecef(lead + np.array([80.0, 0.0, 0.0]))
        near = geo.world_to_ecef(lead + np.array([30.0, 20.0, 0.0]))
        tx.sendto(encode_detonation(exercise=1, firing=(4, 4, 4), location_ecef_m=far,
                                    munition_type=munition), bridge.receiver.address)  # fmt: skip
        bridge.receiver.wait(1.0)
        time.sleep(0.05)
        rec = kernel.step()
        bridge.publish(rec.manifest)
        assert kernel.constraints.threat_level is ThreatLevel.LOW
        assert bridge.detonations == {"received": 1, "far": 1}
        tx.sendto(encode_detonation(exercise=1, firing=(4, 4, 4), location_ecef_m=near,
                                    munition_type=munition), bridge.receiver.address)  # fmt: skip
        bridge.receiver.wait(1.0)
        time.sleep(0.05)
        rec = kernel.step()
    finally:
        tx.close()
        bridge.close()
        kernel.close()
    assert kernel.constraints.threat_level is ThreatLevel.HIGH
    (applied,) = [r for r in rec.events if r.event_type == "POPUP_THREAT"]
    assert applied.result == "APPLIED" and applied.detail == "threat LOW -> HIGH"
    assert applied.event_id >= 2**52
    assert bridge.detonations["threat"] == 1


def _fuzz(rng: np.random.Generator, valid: list[bytes]) -> bytes:
    """One hostile datagram: a mutated valid PDU, random bytes, a bad header or a bundle."""
    base = bytearray(valid[int(rng.integers(len(valid)))])
    mode = int(rng.integers(9))
    if mode == 0:  # bit flips anywhere
        for i in rng.integers(0, len(base), int(rng.integers(1, 8))):
            base[i] ^= 1 << int(rng.integers(8))
        return bytes(base)
    if mode == 1:  # truncated (length field left as is)
        return bytes(base[: int(rng.integers(0, len(base)))])
    if mode == 2:  # random bytes of random length
        return rng.bytes(int(rng.integers(0, 300)))
    if mode == 3:  # wrong length field
        struct.pack_into(">H", base, 8, int(rng.integers(0, 65536)))
        return bytes(base)
    if mode == 4:  # unknown version or PDU type
        base[int(rng.choice([0, 2]))] = int(rng.integers(0, 256))
        return bytes(base)
    if mode == 5:  # a NaN, an inf or a huge value in a float field of the body
        off = int(rng.integers(12, len(base) - 8))
        value = [math.nan, math.inf, -math.inf, 1e300][int(rng.integers(4))]
        struct.pack_into(">d", base, off, value)
        return bytes(base)
    if mode == 6:  # bundle of two, the second cut short
        other = valid[int(rng.integers(len(valid)))]
        return bytes(base) + other[: int(rng.integers(1, len(other)))]
    if mode == 7:  # bundle of two whole PDUs (valid DIS 7)
        return bytes(base) + valid[int(rng.integers(len(valid)))]
    return bytes(base)  # untouched


def test_ten_thousand_fuzzed_pdus_are_counted_and_never_stop_the_bridge(bridge):
    valid = [
        foreign_pdu((float(i * 37 % 900), float(-i * 53 % 700), 300.0), (1.0, 2.0, 0.0), entity=i)
        for i in range(1, 6)
    ] + [
        encode_detonation(exercise=1, firing=(4, 4, 4), location_ecef_m=GEO.world_to_ecef(
            np.array([10.0, 10.0, 300.0])), munition_type=DisEntityType(kind=2))
    ]  # fmt: skip
    bridge.publish(manifest(0, [vehicle(position=(0.0, 0.0, 300.0))]))
    rng = np.random.default_rng(2026)
    receiver = bridge.receiver
    n = 10_000
    pdus_total = 0
    batch = []
    for k in range(n):
        for rec in receiver.feed(_fuzz(rng, valid)):
            pdus_total += 1
            if hasattr(rec, "euler_rad"):
                batch.append(rec)
        if k % 100 == 99:  # what one poll of a busy tick hands the foreign entities
            bridge.foreign.apply_many(batch, bridge.clock())
            batch = []
    counts = receiver.counts.as_dict()
    assert counts["datagrams"] == n
    for reason in ("truncated", "length_mismatch", "version", "unsupported_type", "non_finite"):
        assert counts["dropped"].get(reason, 0) > 0, (reason, counts["dropped"])
    assert pdus_total > 1000  # plenty got through (untouched, bundled or harmlessly flipped)
    # every entity that got through makes a valid manifest entity
    bridge.augment(manifest(1, [vehicle(position=(0.0, 0.0, 300.0))]))
    # and the socket path still works after the storm, in the same bridge
    for i, data in enumerate(valid[:5]):
        bridge.send(b"\x07\x01\x01" + rng.bytes(9))  # garbage between good datagrams
        bridge.send(data)
        assert split_datagram(data)  # (sanity: valid input splits)
        del i
    seen = sum(receiver.counts.pdus.values())
    deadline = time.monotonic() + 5.0
    while sum(receiver.counts.pdus.values()) < seen + 5 and time.monotonic() < deadline:
        receiver.wait(0.05)
        bridge.events(2, "dis-test", 0.2)
    assert sum(receiver.counts.pdus.values()) == seen + 5
    assert {e.id for e in foreign_of(bridge.augment(manifest(2, [])))} >= {
        f"dis-7-9-{i}" for i in range(1, 6)
    }
