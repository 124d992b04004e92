"""Per-entity rules that messages apply to their whole entity list in one pass.

`ScenarioManifest` and `TelemetryPacket` check the unit quaternion, the id pattern and unknown
keys of their entities in batch (see `mjtestbed.icd.models._entity_list`). These tests pin that
every input path still enforces each rule with the entity model's own error, and that a message
accepts exactly what the entity model accepts on its own.
"""

from __future__ import annotations

import json
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from mjtestbed.enums import OperationalStatus
from mjtestbed.icd import (
    DropReason,
    EntityKind,
    EntityState,
    EntityTelemetry,
    IcdParseError,
    ScenarioManifest,
    TelemetryPacket,
    example_manifest,
    example_messages,
    parse_manifest,
    parse_telemetry,
)
from mjtestbed.icd.models import QUAT_NORM_TOLERANCE


def _manifest(n: int = 3) -> dict:
    return json.loads(example_manifest(n).to_json_bytes())


def _errors(exc: pytest.ExceptionInfo[ValidationError]) -> list[tuple[str, tuple]]:
    return [(e["type"], e["loc"]) for e in exc.value.errors()]


def _accepted(build) -> bool:
    try:
        build()
    except (ValidationError, IcdParseError):
        return False
    return True


BAD_ENTITY = [
    ({"quat_wxyz": [1.0, 1.0, 0.0, 0.0]}, "value_error", "quat_wxyz", "unit quaternion"),
    ({"quat_wxyz": [0.0, 0.0, 0.0, 0.0]}, "value_error", "quat_wxyz", "has norm 0"),
    ({"id": "has space"}, "string_pattern_mismatch", "id", "should match pattern"),
    ({"id": "line\n"}, "string_pattern_mismatch", "id", "should match pattern"),
    ({"id": "del\x7f"}, "string_pattern_mismatch", "id", "should match pattern"),
    ({"id": "café"}, "string_pattern_mismatch", "id", "should match pattern"),
    ({"turret": 1}, "extra_forbidden", "turret", "Extra inputs are not permitted"),
]


@pytest.mark.parametrize(("update", "kind", "field", "text"), BAD_ENTITY)
def test_every_batch_rule_holds_for_dicts_json_and_the_entity_alone(update, kind, field, text):
    data = _manifest(3)
    data["entities"][1].update(update)
    with pytest.raises(ValidationError) as exc:
        ScenarioManifest.model_validate(data)
    assert _errors(exc) == [(kind, ("entities", 1, field))]
    assert text in str(exc.value)
    with pytest.raises(IcdParseError) as wire:
        parse_manifest(json.dumps(data, ensure_ascii=False).encode())
    assert wire.value.reason is DropReason.SCHEMA_INVALID
    assert f"entities.1.{field}" in str(wire.value)
    with pytest.raises(ValidationError) as alone:
        EntityState.model_validate(data["entities"][1])
    assert _errors(alone) == [(kind, (field,))]


def test_ids_that_held_before_do_not_let_a_changed_id_set_through():
    # The ids of the last manifest that held are remembered: a bad or repeated id after them,
    # by the models or the fast codec, is still refused with its rule.
    from mjtestbed.icd import fast as icd_fast

    data = _manifest(3)
    ScenarioManifest.model_validate(data)
    icd_fast.decode(ScenarioManifest, json.dumps(data).encode())
    for ident, rule in ((data["entities"][0]["id"], "duplicate"), ("has space", "pattern")):
        bad = json.loads(json.dumps(data))
        bad["entities"][2]["id"] = ident
        with pytest.raises(ValidationError, match=rule):
            ScenarioManifest.model_validate(bad)
        with pytest.raises(IcdParseError, match=rule):
            icd_fast.decode(ScenarioManifest, json.dumps(bad).encode())
    ScenarioManifest.model_validate(data)  # and the first ids hold again


def test_unknown_keys_are_refused_whatever_iterable_holds_the_entities():
    data = _manifest(3)
    data["entities"][2]["turret"] = 1
    for entities in (list, tuple, iter, lambda v: (e for e in v)):
        with pytest.raises(ValidationError) as exc:
            ScenarioManifest.model_validate(dict(data, entities=entities(data["entities"])))
        assert _errors(exc) == [("extra_forbidden", ("entities", 2, "turret"))]
    ok = _manifest(3)
    built = ScenarioManifest.model_validate(dict(ok, entities=iter(ok["entities"])))
    assert built == example_manifest(3)


def test_unknown_keys_are_found_in_dict_subclasses_and_beside_model_instances():
    class Hiding(dict):
        def __iter__(self):
            return iter(())

    data = _manifest(3)
    hidden = Hiding(data["entities"][1])
    dict.__setitem__(hidden, "turret", 1)
    with pytest.raises(ValidationError) as exc:
        ScenarioManifest.model_validate(dict(data, entities=[data["entities"][0], hidden]))
    assert _errors(exc) == [("extra_forbidden", ("entities", 1, "turret"))]

    instances = example_manifest(3).entities
    mixed = [instances[0], dict(data["entities"][1], turret=1), instances[2]]
    with pytest.raises(ValidationError) as exc:
        ScenarioManifest.model_validate(dict(data, entities=mixed))
    assert _errors(exc) == [("extra_forbidden", ("entities", 1, "turret"))]

    data["entities"][0][7] = "x"
    with pytest.raises(ValidationError) as exc:
        ScenarioManifest.model_validate(data)
    assert _errors(exc) == [("invalid_key", ("entities", 0, 7))]


def test_unvalidated_entity_instances_are_checked_by_the_manifest():
    data = _manifest(2)
    good = EntityState.model_validate(data["entities"][0])
    bad_quat = good.model_construct(**dict(good.__dict__, quat_wxyz=(2.0, 0.0, 0.0, 0.0)))
    bad_id = good.model_construct(**dict(good.__dict__, id="no spaces please"))
    for bad, field in ((bad_quat, "quat_wxyz"), (bad_id, "id")):
        with pytest.raises(ValidationError) as exc:
            ScenarioManifest.model_validate(dict(data, entities=[good.model_copy(), bad]))
        assert _errors(exc)[0][1] == ("entities", 1, field)


def test_entity_lists_that_are_not_iterables_of_entities_are_refused():
    data = _manifest(1)
    for bad in ("abc", b"abc", {"a": 1}, 5, [1, 2], [[{}]]):
        with pytest.raises(ValidationError, match="entities"):
            ScenarioManifest.model_validate(dict(data, entities=bad))


@settings(max_examples=200, deadline=None)
@given(
    w=st.floats(-1.1, 1.1),
    z=st.floats(-1.1, 1.1),
    scale=st.sampled_from(
        [1.0, 1.0 + QUAT_NORM_TOLERANCE, 1.0 - QUAT_NORM_TOLERANCE, 1.0 + 2e-3, 0.5]
    ),
    nudge=st.integers(-3, 3),
)
def test_manifest_accepts_exactly_the_quaternions_an_entity_accepts(w, z, scale, nudge):
    norm = math.hypot(w, z)
    if norm == 0.0:
        return
    k = scale / norm
    q = [w * k, 0.0, 0.0, z * k]
    for _ in range(abs(nudge)):  # land a few ulp either side of the band edges
        q[0] = math.nextafter(q[0], math.inf if nudge > 0 else -math.inf)
    data = _manifest(1)
    data["entities"][0]["quat_wxyz"] = q
    alone = _accepted(lambda: EntityState.model_validate(data["entities"][0]))
    assert _accepted(lambda: ScenarioManifest.model_validate(data)) is alone
    assert _accepted(lambda: parse_manifest(json.dumps(data))) is alone


@settings(max_examples=200, deadline=None)
@given(ident=st.text(st.characters(min_codepoint=0, max_codepoint=0x2FF), min_size=1, max_size=8))
def test_manifest_accepts_exactly_the_ids_an_entity_accepts(ident):
    data = _manifest(1)
    data["entities"][0]["id"] = ident
    alone = _accepted(lambda: EntityState.model_validate(data["entities"][0]))
    assert _accepted(lambda: ScenarioManifest.model_validate(data)) is alone


def test_telemetry_packets_apply_the_same_batch_rules():
    base = json.loads(example_messages()["telemetry_packet"].to_json_bytes())
    for update, kind, field in (
        ({"quat_wxyz": [0.5, 0.0, 0.0, 0.0]}, "value_error", "quat_wxyz"),
        ({"entity_id": "two words"}, "string_pattern_mismatch", "entity_id"),
        ({"spare": 0}, "extra_forbidden", "spare"),
    ):
        data = json.loads(json.dumps(base))
        data["entities"][1].update(update)
        with pytest.raises(ValidationError) as exc:
            TelemetryPacket.model_validate(data)
        assert _errors(exc) == [(kind, ("entities", 1, field))]
        with pytest.raises(IcdParseError, match=f"entities.1.{field}"):
            parse_telemetry(json.dumps(data))
        with pytest.raises(ValidationError):
            EntityTelemetry.model_validate(data["entities"][1])
    data = json.loads(json.dumps(base))
    data["entities"][1]["entity_id"] = data["entities"][0]["entity_id"]
    with pytest.raises(ValidationError, match=r"entities\[1\] id .* duplicate"):
        TelemetryPacket.model_validate(data)


def test_enum_fields_keep_members_in_python_and_values_on_the_wire():
    m = example_manifest(5)
    e = m.entities[3]
    assert e.kind is EntityKind.SUPPLY_DEPOT and e.status is OperationalStatus.NOMINAL
    assert m.model_dump()["entities"][3]["kind"] is EntityKind.SUPPLY_DEPOT
    assert m.model_dump(mode="json")["entities"][3]["kind"] == "SUPPLY_DEPOT"
    wire = json.loads(m.to_json_bytes())
    assert wire["entities"][3]["kind"] == "SUPPLY_DEPOT"
    assert wire["environment"]["threat_level"] == "ELEVATED"
    assert type(wire["entities"][3]["status"]) is str
