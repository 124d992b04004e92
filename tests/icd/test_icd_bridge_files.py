"""bridge/: committed JSON Schemas match the models, and every example validates (pydantic and
jsonschema); the schemas are strict enough to refuse what the models refuse."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import jsonschema
import pytest

from mjtestbed.cli.icd import bridge_schemas
from mjtestbed.icd import (
    SCHEMA_VERSION,
    WIRE_MESSAGES,
    ScenarioManifest,
    message_type_of,
    parse_message,
    schema_text,
)
from mjtestbed.paths import data_dir

BRIDGE = data_dir("bridge")
EXAMPLES = sorted((BRIDGE / "examples").glob("*.json"))


def _validator(cls) -> jsonschema.Draft202012Validator:
    schema = json.loads((BRIDGE / "schemas" / f"{cls.__name__}.schema.json").read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def test_committed_schemas_match_the_models():
    expected = {name: schema_text(s) for name, s in bridge_schemas().items()}
    committed = {p.name: p.read_text(encoding="utf-8") for p in (BRIDGE / "schemas").glob("*.json")}
    assert sorted(committed) == sorted(expected), "run: mjtestbed icd export bridge/schemas"
    for name, text in expected.items():
        assert committed[name] == text, f"{name} drifted; run: mjtestbed icd export bridge/schemas"


def test_every_message_type_has_an_example_and_the_manifest_one_has_100_entities():
    covered = {message_type_of(p.stem) for p in EXAMPLES}
    assert covered == set(WIRE_MESSAGES)
    big = json.loads((BRIDGE / "examples" / "scenario_manifest_100.json").read_text())
    assert len(big["entities"]) == 100


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_example_validates_with_pydantic_and_jsonschema(path: Path):
    cls = message_type_of(path.stem)
    data = path.read_bytes()
    msg = parse_message(cls, data)
    assert msg.schema_version == SCHEMA_VERSION
    obj = json.loads(data)
    errors = list(_validator(cls).iter_errors(obj))
    assert not errors, [e.message for e in errors]
    assert json.loads(msg.to_json_bytes()) == obj  # the example is exactly what we send


@pytest.mark.parametrize(
    ("example", "mutate"),
    [
        ("scenario_manifest", lambda o: o["entities"][0].update(fuel_pct=-3.0)),
        ("scenario_manifest", lambda o: o["entities"][0].update(ammo=1.5)),
        ("scenario_manifest", lambda o: o["entities"][0].update(kind="TANK")),
        ("scenario_manifest", lambda o: o["entities"][0].update(extra=1)),
        ("scenario_manifest", lambda o: o.update(schema_version="2.0")),
        ("scenario_manifest", lambda o: o.pop("schema_version")),
        ("scenario_manifest", lambda o: o["environment"].update(fog_density=2.0)),
        ("sut_command_tracks", lambda o: o.update(speed_mps=1.0, yaw_rate_rps=0.0)),
        ("sut_command_tracks", lambda o: o.pop("right_track_mps")),
        ("sut_command_waypoint", lambda o: o.update(left_track_mps=1.0)),
        ("telemetry_packet", lambda o: o["entities"][0].update(slip_left=1.5)),
        ("event", lambda o: o.update(event_type="lower")),
    ],
)
def test_schema_and_model_both_refuse_invalid_messages(example, mutate):
    obj = json.loads((BRIDGE / "examples" / f"{example}.json").read_text())
    mutate(obj)
    cls = message_type_of(example)
    assert list(_validator(cls).iter_errors(obj)), "jsonschema accepted an invalid message"
    with pytest.raises(Exception, match=r"\w"):
        parse_message(cls, json.dumps(obj))


def test_export_cli_writes_the_committed_files(tmp_path: Path):
    out = tmp_path / "schemas"
    subprocess.run(
        [sys.executable, "-m", "mjtestbed", "icd", "export", str(out)], check=True, timeout=60
    )
    for p in (BRIDGE / "schemas").glob("*.json"):
        assert (out / p.name).read_text() == p.read_text()
    check = subprocess.run(
        [sys.executable, "-m", "mjtestbed", "icd", "export", "--check", str(BRIDGE / "schemas")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert check.returncode == 0, check.stderr


def test_validate_cli_names_the_bad_field(tmp_path: Path):
    obj = json.loads((BRIDGE / "examples" / "scenario_manifest.json").read_text())
    obj["entities"][1]["fuel_pct"] = 130.0
    bad = tmp_path / "manifest_bad.json"
    bad.write_text(json.dumps(obj))
    good = BRIDGE / "examples" / "scenario_manifest.json"
    res = subprocess.run(
        [sys.executable, "-m", "mjtestbed", "icd", "validate", str(good), str(bad)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 2
    assert "valid ScenarioManifest" in res.stdout
    err = " ".join(res.stderr.split())  # the root CLI's console may wrap long lines
    assert "entities.1.fuel_pct=130.0" in err and "less than or equal to 100" in err


def test_examples_are_current_with_the_generator():
    res = subprocess.run(
        [sys.executable, "-m", "mjtestbed", "icd", "examples", "--check", str(BRIDGE / "examples")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 0, res.stderr
    assert ScenarioManifest  # the 100-entity example is built by example_manifest(100)


def test_validate_cli_checks_every_line_of_a_jsonl_stream(tmp_path: Path):
    good = (BRIDGE / "examples" / "scenario_manifest.json").read_bytes()
    line = json.dumps(json.loads(good))
    ok = tmp_path / "stream.jsonl"
    ok.write_text(f"{line}\n{line}\n\n")
    res = subprocess.run(
        [sys.executable, "-m", "mjtestbed", "icd", "validate", "--type", "manifest", str(ok)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 0, res.stderr
    assert "2 valid ScenarioManifest message(s)" in res.stdout
    bad = tmp_path / "bad.jsonl"
    bad.write_text(f"{line}\n{line[:-20]}\n")
    res = subprocess.run(
        [sys.executable, "-m", "mjtestbed", "icd", "validate", "-t", "manifest", str(bad)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 2
    assert "bad.jsonl:2:" in " ".join(res.stderr.split()).replace(" ", "")
