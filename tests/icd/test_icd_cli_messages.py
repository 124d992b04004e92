"""``mjtestbed icd`` user errors as a user sees them: the type detected from the keys, the
offending value (not its type) in messages, and ``--check`` outside the repository."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from pydantic import ValidationError

from mjtestbed.icd import ScenarioManifest, format_validation_error
from mjtestbed.paths import data_dir

EXAMPLES = data_dir("bridge") / "examples"


def _icd(*args: str, cwd: Path | None = None) -> tuple[int, str, str]:
    proc = subprocess.run(
        [sys.executable, "-m", "mjtestbed", "icd", *args],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=cwd,
    )
    assert "Traceback" not in proc.stderr, proc.stderr
    return proc.returncode, proc.stdout, " ".join(proc.stderr.split())


def _manifest() -> dict:
    return json.loads((EXAMPLES / "scenario_manifest.json").read_text())


def test_type_comes_from_the_keys_when_the_file_name_names_none(tmp_path: Path):
    names = {
        "scenario_manifest.json": "ScenarioManifest",
        "telemetry_packet.json": "TelemetryPacket",
        "sut_command_tracks.json": "SutCommand",
        "event.json": "Event",
    }
    files = []
    for i, example in enumerate(names):
        files.append(tmp_path / f"capture{i}.json")
        shutil.copy(EXAMPLES / example, files[-1])
    rc, out, err = _icd("validate", *map(str, files))
    assert rc == 0, err
    for i, cls in enumerate(names.values()):
        assert f"capture{i}.json: valid {cls}" in out
    mixed = tmp_path / "capture.jsonl"
    mixed.write_text(
        "\n".join(json.dumps(json.loads((EXAMPLES / e).read_text())) for e in names) + "\n"
    )
    rc, out, err = _icd("validate", str(mixed))
    assert rc == 0, err
    assert "4 valid messages (1 ScenarioManifest, 1 TelemetryPacket, 1 SutCommand, 1 Event)" in out


def test_bad_manifest_names_the_field_the_value_and_the_rule(tmp_path: Path):
    obj = _manifest()
    obj["entities"][0]["quat_wxyz"] = [1.0, 1.0, 0.0, 0.0]
    bad = tmp_path / "bad_manifest.json"
    bad.write_text(json.dumps(obj))
    rc, _, err = _icd("validate", str(bad))
    assert rc == 2
    assert "is unknown" not in err
    assert "entities.0.quat_wxyz=(1.0, 1.0, 0.0, 0.0):" in err
    # the "[w, x, y, z]" in the rule is printed, not eaten as console markup
    assert "a unit quaternion [w, x, y, z] is required" in err


def test_missing_field_prints_no_value_and_a_non_object_prints_it(tmp_path: Path):
    obj = _manifest()
    del obj["scenario_id"]
    (tmp_path / "manifest_a.json").write_text(json.dumps(obj))
    (tmp_path / "manifest_b.json").write_text("[1, 2]")
    rc, _, err = _icd("validate", str(tmp_path / "manifest_a.json"))
    assert rc == 2 and "ScenarioManifest: scenario_id: Field required" in err
    assert "=dict" not in err
    rc, _, err = _icd("validate", str(tmp_path / "manifest_b.json"))
    assert rc == 2 and "<message>=[1, 2]: Input should be an object" in err


def test_undetectable_type_asks_for_type(tmp_path: Path):
    (tmp_path / "thing.json").write_text('{"colour": "red"}')
    (tmp_path / "notes.json").write_text("not json")
    for name in ("thing.json", "notes.json"):
        rc, _, err = _icd("validate", str(tmp_path / name))
        assert rc == 2 and "use --type manifest|telemetry|command|event" in err
    rc, _, err = _icd("validate", str(tmp_path))
    assert rc == 2 and "is a directory" in err


def test_check_outside_the_repo_uses_the_shipped_folders_and_says_not_found(tmp_path: Path):
    for command in ("export", "examples"):
        rc, out, err = _icd(command, "--check", cwd=tmp_path)
        assert rc == 0, err
        assert "match the models" in out
    (tmp_path / "empty").mkdir()
    rc, _, err = _icd("export", "--check", "empty", cwd=tmp_path)
    flat = " ".join(err.split())  # rich wraps long lines
    assert rc == 2 and "Event.schema.json" in flat and "schema.json not found" in flat
    assert "LockstepObservation.schema.json" in flat and "differ" not in flat
    rc, _, err = _icd("examples", "--check", "nowhere", cwd=tmp_path)
    assert rc == 2 and "nowhere: folder not found" in err
    assert not (tmp_path / "bridge").exists()


def test_format_validation_error_bounds_values_and_renames_fields():
    obj = _manifest()
    obj["entities"][0]["fuel_pct"] = -3.0
    del obj["tick"]
    with pytest.raises(ValidationError) as info:
        ScenarioManifest.model_validate(obj)
    text = format_validation_error(info.value, names={"tick": "--tick"})
    assert "--tick: Field required" in text
    assert "entities.0.fuel_pct=-3.0: Input should be greater than or equal to 0" in text
    with pytest.raises(ValidationError) as info:
        ScenarioManifest.model_validate({**_manifest(), "entities": "x" * 500})
    assert len(format_validation_error(info.value)) < 200
