"""Entity State PDUs out: DIS orientation of known poses, the heartbeat and dead-reckoning rules."""

from __future__ import annotations

import math

import numpy as np
import pytest
from dis_helpers import manifest, vehicle
from opendis.PduFactory import createPdu
from opendis.RangeCoordinates import GPS

from mjtestbed.terrain.geo import GeoReference
from mjtestbed.transport.dis import DisSettings, EntityStateSender
from mjtestbed.transport.dis_pdu import (
    APPEARANCE_DAMAGE_SHIFT,
    APPEARANCE_DEACTIVATED,
    APPEARANCE_MOBILITY_KILL,
    decode_pdu,
    matrix_from_dis_euler,
)


def euler_deg(lat: float, lon: float, yaw_deg: float, pitch_up_deg: float = 0.0):
    """DIS (ψ, θ, φ) in degrees of a vehicle at the origin of a map at (lat, lon)."""
    sender = EntityStateSender(DisSettings(), GeoReference.at(lat, lon))
    e = vehicle(yaw_deg=yaw_deg, pitch_up_deg=pitch_up_deg)
    (pdu,) = sender.encode([(e, 0)], 0.0)
    return tuple(math.degrees(a) for a in decode_pdu(pdu).euler_rad)


def same_angles(got, want, tol_deg=1e-4):
    """Angles equal modulo 360°."""
    pairs = zip(got, want, strict=True)
    return all(abs((g - w + 180.0) % 360.0 - 180.0) < tol_deg for g, w in pairs)


@pytest.mark.parametrize(
    ("lat", "yaw_deg", "pitch_deg", "want"),
    [
        # equator, lon 0: east = +Y, north = +Z, up = +X (worked by hand in docs/dis.md)
        (0.0, 0.0, 0.0, (90.0, 0.0, -90.0)),  # heading east
        (0.0, 90.0, 0.0, (0.0, -90.0, 0.0)),  # heading north: nose along the Earth's axis
        (0.0, 0.0, 10.0, (80.0, 0.0, -90.0)),  # heading east, pitched up 10°
        # 45° N, lon 0: north = (-s, 0, c), up = (c, 0, s), east = +Y, with c = s = cos 45°
        (45.0, 0.0, 0.0, (90.0, 0.0, -135.0)),  # heading east
        (45.0, 90.0, 0.0, (180.0, -45.0, 180.0)),  # heading north
        (45.0, 90.0, 10.0, (180.0, -55.0, 180.0)),  # heading north, pitched up 10°
    ],
)
def test_orientation_of_known_poses(lat, yaw_deg, pitch_deg, want):
    assert same_angles(euler_deg(lat, 0.0, yaw_deg, pitch_deg), want), euler_deg(
        lat, 0.0, yaw_deg, pitch_deg
    )


def test_euler_angles_give_back_the_body_axes_in_ecef():
    geo = GeoReference.at(45.0, 7.0, 100.0)
    sender = EntityStateSender(DisSettings(), geo)
    rng = np.random.default_rng(5)
    for _ in range(50):
        yaw, pitch = rng.uniform(-180, 180), rng.uniform(-30, 30)
        p = np.array([rng.uniform(-4e3, 4e3), rng.uniform(-4e3, 4e3), rng.uniform(0, 500)])
        e = vehicle(position=p, yaw_deg=yaw, pitch_up_deg=pitch)
        rec = decode_pdu(sender.encode([(e, 0)], 0.0)[0])
        fwd_world = np.array(
            [
                math.cos(math.radians(pitch)) * math.cos(math.radians(yaw)),
                math.cos(math.radians(pitch)) * math.sin(math.radians(yaw)),
                math.sin(math.radians(pitch)),
            ]
        )
        fwd_ecef = geo.world_to_ecef(p + fwd_world) - geo.world_to_ecef(p)
        got = matrix_from_dis_euler(*rec.euler_rad)[:, 0]
        # the map stretches horizontal lengths by (1 + h / R) against vertical ones at height h;
        # the attitude is the nearest rotation, a few 1e-5 rad from the pitched chord
        np.testing.assert_allclose(got, fwd_ecef / np.linalg.norm(fwd_ecef), atol=1e-4)
        np.testing.assert_allclose(rec.location_ecef_m, geo.world_to_ecef(p), atol=1e-6)


def test_orientation_and_location_agree_with_opendis_range_coordinates():
    """opendis's own llarpy2ecef (local NED heading, pitch, roll -> DIS ECEF Euler angles) is an
    independent implementation: ours agrees with it over random places and attitudes."""
    gps = GPS()
    rng = np.random.default_rng(3)
    for _ in range(100):
        lat, lon = rng.uniform(-80, 80), rng.uniform(-180, 180)
        yaw, pitch = rng.uniform(-180, 180), rng.uniform(-60, 60)
        sender = EntityStateSender(DisSettings(), GeoReference.at(lat, lon, 0.0))
        e = vehicle(yaw_deg=yaw, pitch_up_deg=pitch)
        rec = decode_pdu(sender.encode([(e, 0)], 0.0)[0])
        heading = math.radians(90.0 - yaw)  # clockwise from north
        *xyz, psi, theta, phi = gps.llarpy2ecef(
            math.radians(lat), math.radians(lon), 0.0, 0.0, math.radians(pitch), heading
        )
        theirs = matrix_from_dis_euler(psi, theta, phi)
        assert np.abs(matrix_from_dis_euler(*rec.euler_rad) - theirs).max() < 1e-6
        np.testing.assert_allclose(rec.location_ecef_m, xyz, atol=1e-3)


def test_pdu_fields_parse_back_with_opendis():
    geo = GeoReference.at(45.0, 7.0)
    settings = DisSettings(exercise=9, site=21, application=77, force_id=2)
    sender = EntityStateSender(settings, geo)
    e = vehicle("convoy-lead", position=(120.0, -40.0, 310.0), velocity=(3.0, 4.0, 0.0))
    (data,) = sender.encode([(e, 0)], 12.5)
    pdu = createPdu(data)
    assert type(pdu).__name__ == "EntityStatePdu"
    assert (pdu.protocolVersion, pdu.exerciseID, pdu.pduType, pdu.protocolFamily) == (7, 9, 1, 1)
    assert pdu.length == len(data) == 144
    assert (pdu.entityID.siteID, pdu.entityID.applicationID, pdu.entityID.entityID) == (21, 77, 1)
    assert pdu.forceId == 2
    assert pdu.marking.charactersString() == "convoy-lead"
    t = pdu.entityType
    assert (t.entityKind, t.domain, t.country, t.category) == (1, 1, 225, 9)
    assert pdu.deadReckoningParameters.deadReckoningAlgorithm == 2
    v = pdu.entityLinearVelocity
    np.testing.assert_allclose(
        [v.x, v.y, v.z], geo.world_vector_to_ecef(e.position_m, e.velocity_mps), atol=1e-4
    )
    # relative timestamp: 12.5 s past the hour in units of 3600 s / 2^31, low bit 0
    assert pdu.timestamp & 1 == 0
    assert (pdu.timestamp >> 1) * 3600.0 / 2**31 == pytest.approx(12.5, abs=1e-5)


def test_entity_types_are_configurable_per_entity_and_per_kind():
    settings = DisSettings.model_validate(
        {
            "entity_types": {
                "WHEELED_VEHICLE": {"category": 6, "country": 78},
                "vehicle-1": {"kind": 1, "domain": 1, "country": 13, "category": 1, "specific": 3},
            }
        }
    )
    sender = EntityStateSender(settings, GeoReference.at(0.0, 0.0))
    ents = [vehicle("vehicle-0"), vehicle("vehicle-1"), vehicle("truck", kind="WHEELED_VEHICLE")]
    types = [decode_pdu(p).entity_type for p in sender.encode([(e, 0) for e in ents], 0.0)]
    assert types == [(1, 1, 225, 9, 0, 0, 0), (1, 1, 13, 1, 0, 3, 0), (1, 1, 78, 6, 0, 0, 0)]


def drive(sender: EntityStateSender, n_ticks: int, state_at) -> list[tuple[int, str]]:
    """Feed ``n_ticks`` manifests at 10 Hz; the (tick, reason) of every PDU sent."""
    sent = []
    for k in range(n_ticks + 1):
        before = dict(sender.stats.by_reason)
        sender.update(manifest(k, [state_at(k * 0.1)]))
        for reason, n in sender.stats.by_reason.items():
            if n > before.get(reason, 0):
                sent.append((k, reason))
    return sent


def test_a_well_predicted_vehicle_sends_only_heartbeats():
    sender = EntityStateSender(DisSettings(), GeoReference.at(45.0, 7.0))
    sent = drive(sender, 200, lambda t: vehicle(position=(5.0 * t, 0, 0), velocity=(5.0, 0, 0)))
    assert sent == [(0, "first"), (50, "heartbeat"), (100, "heartbeat"), (150, "heartbeat"),
                    (200, "heartbeat")]  # fmt: skip
    st = sender.stats.as_dict()
    assert st["entity_ticks"] == 201 and st["pdus_sent"] == 5 and st["saved"] == 196


def test_position_threshold_1_m():
    # moving at 3 m/s but reporting no velocity: the held position is 1.2 m off after 0.4 s
    sender = EntityStateSender(DisSettings(), GeoReference.at(45.0, 7.0))
    sent = drive(sender, 40, lambda t: vehicle(position=(3.0 * t, 0, 0)))
    assert sent == [(0, "first")] + [(k, "position") for k in range(4, 41, 4)]
    # a larger threshold sends less: 2.5 m is passed after 0.9 s
    lax = EntityStateSender(DisSettings(position_threshold_m=2.5), GeoReference.at(45.0, 7.0))
    assert drive(lax, 40, lambda t: vehicle(position=(3.0 * t, 0, 0)))[1:] == [
        (k, "position") for k in range(9, 41, 9)
    ]


def test_orientation_threshold_3_deg():
    # turning at 8 deg/s on the spot: 2.4° off the held attitude after 0.3 s, 3.2° after 0.4 s
    sender = EntityStateSender(DisSettings(), GeoReference.at(45.0, 7.0))
    sent = drive(sender, 20, lambda t: vehicle(yaw_deg=8.0 * t))
    assert sent == [(0, "first"), (4, "orientation"), (8, "orientation"), (12, "orientation"),
                    (16, "orientation"), (20, "orientation")]  # fmt: skip


def test_a_quaternion_just_off_unit_norm_is_the_same_attitude():
    sender = EntityStateSender(DisSettings(), GeoReference.at(45.0, 7.0))
    base = vehicle(yaw_deg=20.0)
    for k in range(5):
        scale = 1.0 + (0.0009 if k % 2 else -0.0009)  # inside the ICD's 1e-3 tolerance
        e = base.model_copy(update={"quat_wxyz": tuple(c * scale for c in base.quat_wxyz)})
        sender.update(manifest(k, [e]))
    assert sender.stats.by_reason == {"first": 1}


def test_disabled_sets_the_mobility_kill_and_damage_bits_at_once():
    sender = EntityStateSender(DisSettings(), GeoReference.at(45.0, 7.0))
    sender.update(manifest(0, [vehicle()]))
    sender.update(manifest(1, [vehicle(status="DISABLED")]))
    assert sender.stats.by_reason == {"first": 1, "appearance": 1}
    (pdu,) = sender.encode([(vehicle(status="DISABLED"), 2 | (1 << 3))], 0.2)
    assert decode_pdu(pdu).appearance == APPEARANCE_MOBILITY_KILL | (1 << APPEARANCE_DAMAGE_SHIFT)
    assert sender.deactivate(0.3) == 1
    assert sender.stats.by_reason["deactivate"] == 1
    assert sender._sent["vehicle-0"].appearance & APPEARANCE_DEACTIVATED == 0


def test_a_supply_depot_is_sent_as_a_land_cultural_feature_and_a_threat_is_not():
    import socket

    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(5.0)
    sender = EntityStateSender(DisSettings(), GeoReference.at(45.0, 7.0), [rx.getsockname()[1]])
    try:
        ents = [
            vehicle("tanker-1", (10.0, 0.0, 0.0), kind="WHEELED_VEHICLE"),
            vehicle("depot-a", (0.0, 0.0, 0.0), kind="SUPPLY_DEPOT"),
            vehicle("t1", (50.0, 50.0, 3.0), kind="THREAT"),
        ]
        assert sender.update(manifest(0, ents)) == 2
        got = {}
        for _ in range(2):
            pdu = rx.recv(2048)
            rec = decode_pdu(pdu)
            got[rec.marking] = rec.entity_type
            assert createPdu(pdu).entityType.entityKind == rec.entity_type[0]  # opendis agrees
        assert got == {"tanker-1": (1, 1, 225, 7, 0, 0, 0), "depot-a": (5, 1, 225, 0, 0, 0, 0)}
    finally:
        sender.close()
        rx.close()


def test_a_tanker_is_sent_as_a_hemtt_and_a_type_given_by_id_wins():
    from mjtestbed.kernel import EnvironmentLogicKernel, load_config
    from mjtestbed.paths import data_dir
    from mjtestbed.sil.session import SilSession
    from mjtestbed.transport.dis import TANKER_ENTITY_TYPE

    cfg = load_config(data_dir("experiments") / "rendezvous_default.toml")
    kernel = EnvironmentLogicKernel(cfg.override({"backend": "kinematic"}), 3)
    session = SilSession(cfg, 3, physics="kinematic", dis_to=["127.0.0.1:9"])
    bridge = session._dis_bridge(kernel)  # what a SIL session with --dis-to sends
    try:
        s = bridge.sender.settings
        assert s.entity_type("tanker-1", "TRACKED_VEHICLE") == TANKER_ENTITY_TYPE
        assert TANKER_ENTITY_TYPE.as_tuple() == (1, 1, 225, 7, 19, 0, 0)
        assert s.entity_type("alpha", "TRACKED_VEHICLE").as_tuple() == (1, 1, 225, 9, 0, 0, 0)
    finally:
        bridge.close()
    mine = DisSettings(entity_types={"tanker-1": {"category": 7, "subcategory": 19, "specific": 2}})
    assert mine.with_tankers(["tanker-1"]).entity_type("tanker-1", "TRACKED_VEHICLE").specific == 2
