"""The fast codec (msgspec structs) against the pydantic models: same verdict, same drop reason.

Every example in ``bridge/examples`` and more than 10,000 mutated messages are judged by both.
The structs' own verdict (before any fallback to the models) must equal the models' verdict,
accepted messages must be equal, and the public ``decode`` must raise the models' reason and
message for refused ones.
"""

from __future__ import annotations

import copy
import json
import math
import random
from collections import Counter
from pathlib import Path
from typing import Any

import msgspec
import pytest
from pydantic import ValidationError

from mjtestbed.icd import (
    IcdParseError,
    Message,
    ScenarioManifest,
    SutCommand,
    TelemetryPacket,
    example_manifest,
    message_type_of,
    parse_message,
)
from mjtestbed.icd import fast as icd_fast

EXAMPLES = Path(__file__).resolve().parents[2] / "bridge" / "examples"

_POOL: list[Any] = [
    -1, 0, 1, 7, -0.0, 0.5, 1.5, -3.0, 23.99, 24.0, 89.9, 90.0, 90.0001, 100.0, 100.0000001,
    359.99, 360.0, 1e16, 1e308, -1e-320, 2**53, 2**53 + 1, 2**63, 2**64, -(2**63),
    "", "x", "x" * 64, "x" * 65, "x" * 257, "a b", "tab\tid", "é", "é" * 64, "ok\n",
    "1.0", "1.1", "1.2", "2.0", "TRACKED_VEHICLE", "FOREIGN_ENTITY", "tracked_vehicle",
    "NOMINAL", "DISABLED", "HIGH", "LOW", "MUJOCO", "CHAOS", "THREAT_VECTOR",
    "POPUP_THREAT", "POPUP_THREAT\n", "lower_case", "A__B", "tracked-vehicle-0000",
    True, False, None, [], [1.0], [1.0, 2.0], [1.0, 0.0, 0.0], [1, 0, 0],
    [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [1, 0, 0, 0], [0.7071, 0.0, 0.0, 0.7071],
    [0.9995, 0.0, 0.0, 0.0], [1.0, "0", 0.0, 0.0], [True, 0.0, 0.0], {}, {"x": 1},
    [[1.0, 2.0, 3.0]],
]  # fmt: skip

_TOKENS = ["NaN", "Infinity", "-Infinity", "1e999", "-1e999", "1e400", "01", "1.", ".5", "+1"]


def _paths(node: Any, prefix: tuple = ()) -> list[tuple]:
    out = [prefix]
    if isinstance(node, dict):
        for k, v in node.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node[:6]):
            out += _paths(v, (*prefix, i))
    return out


def _get(doc: Any, path: tuple) -> Any:
    for p in path:
        doc = doc[p]
    return doc


def _set(doc: Any, path: tuple, value: Any) -> None:
    _get(doc, path[:-1])[path[-1]] = value


def _dump(doc: Any) -> bytes:
    return json.dumps(doc, separators=(",", ":"), ensure_ascii=False).encode()


def mutations(doc: dict, rng: random.Random, n: int) -> list[bytes]:
    """``n`` mutated encodings of ``doc``: field values, keys, numbers, tokens and bytes."""
    paths = [p for p in _paths(doc) if p]
    out: list[bytes] = []
    while len(out) < n:
        d = copy.deepcopy(doc)
        path = rng.choice(paths)
        op = rng.random()
        value = _get(d, path)
        if op < 0.45:
            _set(d, path, copy.deepcopy(rng.choice(_POOL)))
        elif op < 0.55 and isinstance(_get(d, path[:-1]), dict):
            del _get(d, path[:-1])[path[-1]]
        elif op < 0.62 and isinstance(value, dict):
            value[rng.choice(["extra", "Tick", "id ", "speed_mps", "tick"])] = rng.choice(_POOL)
        elif op < 0.75 and isinstance(value, int | float) and not isinstance(value, bool):
            fn = rng.choice(
                [
                    lambda x: -x,
                    lambda x: x + 1e-9,
                    lambda x: x * 1e10,
                    lambda x: float(x),
                    lambda x: int(x) if math.isfinite(x) else x,
                    lambda x: x + 1000.0,
                    lambda x: x - 1000.0,
                    lambda x: x * 1.0000001,
                ]
            )
            _set(d, path, fn(value))
        elif op < 0.82 and isinstance(value, int | float) and not isinstance(value, bool):
            _set(d, path, "@@TOKEN@@")
            out.append(_dump(d).replace(b'"@@TOKEN@@"', rng.choice(_TOKENS).encode()))
            continue
        elif op < 0.86 and isinstance(value, list) and value:
            if rng.random() < 0.5:
                value.append(copy.deepcopy(value[-1]))  # a duplicate entity, a 5th component
            else:
                value.pop(rng.randrange(len(value)))
        else:
            data = bytearray(_dump(d))
            kind = rng.randrange(6)
            i = rng.randrange(len(data))
            if kind == 0:
                data = data[:i]
            elif kind == 1:
                data[i] = rng.randrange(256)
            elif kind == 2:
                data[i:i] = rng.choice([b" ", b",", b"}", b"\xc3", b"\\", b'"', b"\x00"])
            elif kind == 3:
                data = bytearray(b'{"tick":1,' + bytes(data[1:]))  # a repeated key
            elif kind == 4:
                data += rng.choice([b" ", b"\n", b" x", b"{}"])
            else:
                data = bytearray(b" \t\r\n" + bytes(data))
            out.append(bytes(data))
            continue
        out.append(_dump(d))
    return out


def fast_verdict(cls: type[Message], data: bytes) -> Any:
    """The structs' own verdict: the struct, or None when they refuse (no fallback)."""
    try:
        msg = icd_fast._decoder_of(cls).decode(data)
        icd_fast._run_checks(cls, msg)
        return msg
    except (msgspec.MsgspecError, ValidationError, ValueError, TypeError):
        return None


def judge(cls: type[Message], data: bytes, tally: Counter) -> None:
    try:
        ref: Any = parse_message(cls, data)
    except IcdParseError as exc:
        ref = exc
    fast = fast_verdict(cls, data)
    if isinstance(ref, IcdParseError):
        assert fast is None, f"structs accept what the models refuse ({ref.reason}): {data[:300]!r}"
        with pytest.raises(IcdParseError) as got:
            icd_fast.decode(cls, data)
        assert got.value.reason is ref.reason and str(got.value) == str(ref)
        tally[ref.reason.value] += 1
    else:
        assert fast is not None, f"structs refuse what the models accept: {data[:300]!r}"
        assert fast.to_model() == ref and fast.schema_version == ref.schema_version
        assert parse_message(cls, icd_fast.encode(fast)) == ref
        tally["accepted"] += 1


def _examples() -> list[tuple[type[Message], bytes]]:
    files = sorted(EXAMPLES.glob("*.json"))
    assert len(files) >= 7
    return [(message_type_of(f.stem), f.read_bytes()) for f in files]


@pytest.mark.parametrize("stem", sorted(f.stem for f in EXAMPLES.glob("*.json")))
def test_every_bridge_example_is_accepted_by_both_and_equal(stem):
    cls = message_type_of(stem)
    data = (EXAMPLES / f"{stem}.json").read_bytes()
    tally: Counter = Counter()
    judge(cls, data, tally)
    assert tally == {"accepted": 1}


def test_ten_thousand_mutated_messages_get_the_same_verdict_and_reason():
    rng = random.Random(20261217)
    bases = _examples()
    small = example_manifest(4, tick=3)
    bases.append((ScenarioManifest, small.to_json_bytes()))
    tally: Counter = Counter()
    total = 0
    for cls, data in bases:
        doc = json.loads(data)
        n = 150 if len(data) > 20_000 else 1700
        for mutated in mutations(doc, rng, n):
            judge(cls, mutated, tally)
            total += 1
    assert total >= 10_000
    assert tally["accepted"] >= 1000, tally
    assert len([r for r in tally if r != "accepted"]) >= 6, tally  # every kind of refusal


def _errors(exc: ValidationError) -> list[tuple]:
    return [(e["type"], e["loc"], e["msg"]) for e in exc.errors(include_url=False)]


def test_build_from_python_values_matches_the_models():
    rng = random.Random(7)
    tally: Counter = Counter()
    for cls, data in _examples():
        doc = json.loads(data)
        for mutated in mutations(doc, rng, 150 if len(data) > 20_000 else 600):
            try:
                fields = json.loads(mutated)
            except ValueError:
                continue
            if not isinstance(fields, dict):
                continue
            try:
                ref: Any = cls.model_validate(fields, context={"unbounded": True})
            except ValidationError as exc:
                ref = exc
            try:
                got: Any = icd_fast.build(cls, fields)
            except ValidationError as exc:
                got = exc
            if isinstance(ref, ValidationError):
                assert isinstance(got, ValidationError), mutated[:200]
                assert _errors(got) == _errors(ref)
                tally["refused"] += 1
            else:
                assert not isinstance(got, ValidationError), mutated[:200]
                assert got.to_model() == ref
                tally["accepted"] += 1
    assert tally["accepted"] > 50 and tally["refused"] > 50


def test_generated_structs_mirror_the_models_fields_and_defaults():
    for cls in (ScenarioManifest, TelemetryPacket, SutCommand):
        struct = icd_fast.struct_type(cls)
        assert struct.__struct_fields__ == tuple(cls.model_fields)
        assert struct.MODEL is cls
    m = icd_fast.build(ScenarioManifest, json.loads(example_manifest(2).to_json_bytes()))
    e = m.entities[0]
    assert type(e).__name__ == "EntityStateStruct" and e.kind.value == "TRACKED_VEHICLE"


def test_build_takes_the_models_instances_as_the_models_do(caplog):
    m = example_manifest(5)
    fields = {name: getattr(m, name) for name in ScenarioManifest.model_fields}
    assert icd_fast.build(ScenarioManifest, fields).to_model() == m
    with pytest.raises(ValidationError, match="world_bounds"):
        icd_fast.build(ScenarioManifest, {**fields, "world_bounds": m.environment})
    assert "fast path refused" not in caplog.text
