"""ICD models: strict validation, error messages that name the field and rule, wire round trip."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from pydantic import ValidationError

from mjtestbed.enums import EventType, OperationalStatus, ThreatLevel
from mjtestbed.errors import IcdError
from mjtestbed.icd import (
    MAX_DATAGRAM_BYTES,
    DropReason,
    EntityState,
    EnvironmentState,
    Event,
    IcdParseError,
    ScenarioManifest,
    SutCommand,
    TelemetryPacket,
    example_manifest,
    example_messages,
    parse_command,
    parse_event,
    parse_manifest,
    parse_message,
)

HEADER = dict(scenario_id="test-1", tick=0, sim_time_s=0.0)


def _manifest_dict(n: int = 3) -> dict:
    return json.loads(example_manifest(n).to_json_bytes())


def _entity(**update) -> dict:
    ent = _manifest_dict(1)["entities"][0]
    ent.update(update)
    return ent


def _build(**entity_update) -> ScenarioManifest:
    data = _manifest_dict(1)
    data["entities"][0].update(entity_update)
    return ScenarioManifest.model_validate(data)


def test_manifest_round_trips_through_wire_bytes():
    m = example_manifest(20)
    back = parse_manifest(m.to_json_bytes())
    assert back == m
    assert back.to_json_bytes() == m.to_json_bytes()
    assert isinstance(back.entities[0].status, OperationalStatus)
    assert back.environment.threat_level is ThreatLevel.ELEVATED


@pytest.mark.parametrize(
    ("update", "field", "rule"),
    [
        ({"fuel_pct": -3.0}, "fuel_pct", "greater than or equal to 0"),
        ({"fuel_pct": 100.5}, "fuel_pct", "less than or equal to 100"),
        ({"ammo": -1}, "ammo", "greater than or equal to 0"),
        ({"ammo": 2.5}, "ammo", "valid integer"),
        ({"ammo": True}, "ammo", "valid integer"),
        ({"fuel_pct": "50"}, "fuel_pct", "valid number"),
        ({"kind": "TANK"}, "kind", "'TRACKED_VEHICLE'"),
        ({"status": "nominal"}, "status", "'NOMINAL'"),
        ({"turret": 1}, "turret", "Extra inputs are not permitted"),
        ({"quat_wxyz": [1.0, 1.0, 0.0, 0.0]}, "quat_wxyz", "unit quaternion"),
        ({"quat_wxyz": [1.0, 0.0, 0.0]}, "quat_wxyz.3", "Field required"),
        ({"heading_deg": 360.0}, "heading_deg", "less than 360"),
        ({"id": "has space"}, "id", "should match pattern"),
        ({"id": ""}, "id", "at least 1 character"),
    ],
)
def test_invalid_entity_values_name_the_field_and_rule(update, field, rule):
    with pytest.raises(ValidationError) as exc:
        _build(**update)
    text = str(exc.value)
    assert f"entities.0.{field}" in text
    assert rule in text


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("field", ["fuel_pct", "position_m", "velocity_mps"])
def test_non_finite_floats_are_refused(field, bad):
    value = bad if field == "fuel_pct" else [0.0, bad, 0.0]
    with pytest.raises(ValidationError, match="finite number"):
        _build(**{field: value})


def test_positions_must_lie_inside_the_declared_world_bounds():
    with pytest.raises(ValidationError, match=r"entities\[0\].*position_m=.*outside world_bounds"):
        _build(position_m=[1000.5, 0.0, 10.0])
    with pytest.raises(ValidationError, match="outside world_bounds"):
        _build(position_m=[0.0, 0.0, 600.0])  # above z_max_m
    _build(position_m=[1000.0, -1000.0, 500.0])  # the bounds are inclusive


def test_world_bounds_must_be_ordered():
    data = _manifest_dict(1)
    data["world_bounds"]["x_max_m"] = data["world_bounds"]["x_min_m"]
    with pytest.raises(ValidationError, match=r"x_min_m=-1000\.0 must be below x_max_m"):
        ScenarioManifest.model_validate(data)


def test_entity_ids_must_be_unique():
    data = _manifest_dict(3)
    data["entities"][2]["id"] = data["entities"][0]["id"]
    with pytest.raises(ValidationError, match=r"entities\[2\] id .* duplicate"):
        ScenarioManifest.model_validate(data)


@pytest.mark.parametrize(
    ("update", "rule"),
    [
        ({"time_of_day_h": 24.0}, "less than 24"),
        ({"visibility_m": 0.0}, "greater than 0"),
        ({"fog_density": 1.5}, "less than or equal to 1"),
        ({"sun_azimuth_deg": -1.0}, "greater than or equal to 0"),
        ({"sun_elevation_deg": 91.0}, "less than or equal to 90"),
        ({"threat_level": "SEVERE"}, "'LOW', 'ELEVATED' or 'HIGH'"),
    ],
)
def test_environment_rules(update, rule):
    data = _manifest_dict(1)["environment"]
    data.update(update)
    with pytest.raises(ValidationError) as exc:
        EnvironmentState.model_validate(data)
    assert next(iter(update)) in str(exc.value)
    assert rule in str(exc.value)


@pytest.mark.parametrize(
    ("update", "field"),
    [
        ({"tick": -1}, "tick"),
        ({"sim_time_s": -0.1}, "sim_time_s"),
        ({"scenario_id": ""}, "scenario_id"),
        ({"scenario_id": "x" * 65}, "scenario_id"),
        ({"schema_version": "2.0"}, "schema_version"),
    ],
)
def test_header_rules(update, field):
    data = _manifest_dict(1)
    data.update(update)
    with pytest.raises(ValidationError, match=field):
        ScenarioManifest.model_validate(data)


def test_python_callers_may_pass_numpy_arrays_and_enum_strings():
    e = EntityState(
        id="v1",
        kind="TRACKED_VEHICLE",
        position_m=np.array([1.0, 2.0, 3.0]),
        quat_wxyz=np.array([1.0, 0.0, 0.0, 0.0], dtype=np.float32),
        velocity_mps=[0, 0, 0],
        fuel_pct=np.float64(50.0),
        status="CRITICAL",
    )
    assert e.position_m == (1.0, 2.0, 3.0)
    assert e.status is OperationalStatus.CRITICAL


def test_models_are_frozen_so_a_validated_message_stays_valid():
    m = example_manifest(2)
    with pytest.raises(ValidationError, match="frozen"):
        m.tick = -5  # type: ignore[misc]
    with pytest.raises(ValidationError, match="frozen"):
        m.entities[0].fuel_pct = -1.0  # type: ignore[misc]


def test_model_copy_with_update_is_validated_again():
    m = example_manifest(2)
    assert m.model_copy(update={"tick": 43}).tick == 43
    assert b'"tick":43' in m.model_copy(update={"tick": 43}).to_json_bytes()
    with pytest.raises(ValidationError, match="tick"):
        m.model_copy(update={"tick": -1})


def test_unvalidated_instances_cannot_be_serialised_for_the_wire():
    fake = ScenarioManifest.model_construct(scenario_id="x", tick=-1)
    assert not fake.validated
    with pytest.raises(IcdError, match="not validated"):
        fake.to_json_bytes()


def test_a_manifest_may_exceed_a_datagram_but_not_the_entity_limit():
    big = example_manifest(400)  # sent as numbered parts (ICD 1.1)
    assert len(big.to_json_bytes()) > MAX_DATAGRAM_BYTES
    row = big.entities[0].model_dump()
    rows = [dict(row, id=f"e-{i}") for i in range(10_001)]
    with pytest.raises(ValidationError, match="entities"):
        ScenarioManifest(**{**big.model_dump(exclude={"entities"}), "entities": rows})


def test_oversized_telemetry_is_an_error_at_construction_naming_the_entity_count():
    item = example_messages()["telemetry_packet"].entities[0].model_dump()
    items = [dict(item, entity_id=f"v-{i}") for i in range(400)]
    header = dict(scenario_id="s", tick=1, sim_time_s=0.1, source="MUJOCO")
    with pytest.raises(IcdError, match=r"TelemetryPacket with 400 entities serialises to"):
        TelemetryPacket(**header, entities=items)
    assert len(TelemetryPacket.unbounded(**header, entities=items).to_json_bytes()) > (
        MAX_DATAGRAM_BYTES
    )


def test_hundred_full_precision_entities_fit_one_datagram_comfortably():
    rng = np.random.default_rng(1)
    ents = [
        EntityState(
            id=f"vehicle-{i:04d}",
            kind="TRACKED_VEHICLE",
            position_m=rng.uniform(0.0, 499.0, 3),
            quat_wxyz=(0.7071067811865476, 0.0, 0.0, 0.7071067811865476),
            velocity_mps=rng.normal(size=3),
            fuel_pct=float(rng.uniform(0, 100)),
            ammo=int(rng.integers(0, 1000)),
            speed_mps=float(rng.uniform(0, 10)),
            slope_deg=float(rng.uniform(0, 40)),
            heading_deg=float(rng.uniform(0, 360)),
        )
        for i in range(100)
    ]
    data = _manifest_dict(0)
    data["entities"] = ents
    size = len(ScenarioManifest.model_validate(data).to_json_bytes())
    assert size < 0.7 * MAX_DATAGRAM_BYTES  # ~41 kB: 100 entities leave room for ~50 more


def test_sut_command_needs_exactly_one_control_mode():
    assert SutCommand(**HEADER, entity_id="v", left_track_mps=1.0, right_track_mps=1.0).mode == (
        "tracks"
    )
    assert SutCommand(**HEADER, entity_id="v", speed_mps=1.0, yaw_rate_rps=0.0).mode == (
        "speed_yaw"
    )
    assert SutCommand(**HEADER, entity_id="v", waypoint_m=(1.0, 2.0)).mode == "waypoint"
    with pytest.raises(ValidationError, match="exactly one control mode"):
        SutCommand(**HEADER, entity_id="v", request_resupply=True)
    with pytest.raises(ValidationError, match="exactly one control mode"):
        SutCommand(**HEADER, entity_id="v", speed_mps=1.0, yaw_rate_rps=0.0, waypoint_m=(0, 0))
    with pytest.raises(ValidationError, match=r"'tracks' is incomplete: \['right_track_mps'\]"):
        SutCommand(**HEADER, entity_id="v", left_track_mps=1.0)
    with pytest.raises(ValidationError, match="yaw_rate_rps"):
        SutCommand(**HEADER, entity_id="v", speed_mps=1.0, yaw_rate_rps=11.0)


def test_event_matches_the_pinned_contract():
    ev = Event(
        **HEADER,
        event_id=3,
        topic="ENVIRONMENT_UPDATE",
        event_type=EventType.WEATHER_DEGRADATION,
        payload={"visibility_m": 500.0, "fog_density": 0.8},
    )
    assert ev.known_type is EventType.WEATHER_DEGRADATION
    assert parse_event(ev.to_json_bytes()) == ev
    unknown = Event(**HEADER, event_id=4, topic="THREAT_VECTOR", event_type="SOLAR_FLARE")
    assert unknown.known_type is None
    assert unknown.payload.threat_level is None
    for bad in ("lower_case", "TRAILING_", "HAS SPACE", ""):
        with pytest.raises(ValidationError, match="event_type"):
            Event(**HEADER, event_id=5, topic="THREAT_VECTOR", event_type=bad)
    with pytest.raises(ValidationError, match="event_id"):
        Event(**HEADER, event_id=-1, topic="THREAT_VECTOR", event_type="X")
    with pytest.raises(ValidationError, match=r"payload\.radius_m"):
        Event(**HEADER, event_id=6, topic="THREAT_VECTOR", event_type="X", payload={"radius_m": 0})
    with pytest.raises(ValidationError, match="topic"):
        Event(**HEADER, event_id=7, topic="WEATHER", event_type="X")


def _valid_command_bytes() -> bytes:
    return example_messages()["sut_command_speed_yaw"].to_json_bytes()


@pytest.mark.parametrize(
    ("data", "reason"),
    [
        (b"\xff\xfe\x00garbage", DropReason.NON_UTF8),
        (b"definitely not json", DropReason.MALFORMED_JSON),
        (b"[1, 2, 3]", DropReason.SCHEMA_INVALID),
        (None, DropReason.TRUNCATED),
        (b'{"schema_version":"1.0","tick":NaN}', DropReason.NAN),
        (b'{"schema_version":"9.9"}', DropReason.VERSION),
    ],
)
def test_parse_errors_carry_a_drop_reason(data, reason):
    if data is None:
        full = _valid_command_bytes()
        data = full[: len(full) // 2]
    with pytest.raises(IcdParseError) as exc:
        parse_command(data)
    assert exc.value.reason is reason
    assert isinstance(exc.value, IcdError)


def test_nan_inside_an_otherwise_valid_message_is_a_nan_drop():
    text = _valid_command_bytes().replace(b'"speed_mps":4.0', b'"speed_mps":NaN')
    with pytest.raises(IcdParseError) as exc:
        parse_command(text)
    assert exc.value.reason is DropReason.NAN
    assert "speed_mps" in str(exc.value)


def test_schema_version_is_required_on_the_wire():
    obj = json.loads(_valid_command_bytes())
    del obj["schema_version"]
    with pytest.raises(IcdParseError, match="schema_version is missing") as exc:
        parse_message(SutCommand, json.dumps(obj))
    assert exc.value.reason is DropReason.VERSION


def test_copy_of_an_unbounded_packet_stays_unbounded():
    item = example_messages()["telemetry_packet"].entities[0].model_dump()
    items = [dict(item, entity_id=f"v-{i}") for i in range(300)]
    big = TelemetryPacket.unbounded(
        scenario_id="s", tick=1, sim_time_s=0.1, source="MUJOCO", entities=items
    )
    later = big.model_copy(update={"tick": 43})
    assert later.tick == 43 and len(later.entities) == 300
    with pytest.raises(IcdError, match="300 entities"):
        TelemetryPacket(**{name: getattr(big, name) for name in TelemetryPacket.model_fields})
