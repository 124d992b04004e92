"""The SIL manifest's entities are validated as columns: the same verdict as decoding the bytes.

``kernel.manifest.fast_manifest`` checks the entity columns with ``icd_fast.items_valid`` and
skips decoding the entities again (``icd_fast.seal_items``). These tests mutate real kernel
columns thousands of times (non-finite and out-of-range numbers, edge values on each bound,
bad ids, wrong enum members, columns of other dtypes or shapes, duplicate ids, non-unit
quaternions, positions outside the world) and require the result to be ``icd_fast.seal``'s,
the decoding reference: the same bytes when accepted, the same reason and message when not,
and never an accepted column set that a receiver would refuse.
"""

from __future__ import annotations

import dataclasses
import math
import random

import msgspec
import numpy as np
import pytest
from wire_edges import FLOAT_EDGES

import mjtestbed.kernel.manifest as manifest_module
from mjtestbed.enums import OperationalStatus
from mjtestbed.icd import (
    ActiveConstraints,
    EntityKind,
    EntityState,
    IcdParseError,
    ScenarioManifest,
)
from mjtestbed.icd import fast as icd_fast
from mjtestbed.kernel import load_config
from mjtestbed.kernel.kernel import EnvironmentLogicKernel
from mjtestbed.kernel.manifest import entity_columns, fast_manifest, manifest_struct

ENTITIES = tuple[icd_fast.struct_type(EntityState), ...]
INT_EDGES = [-1, 0, 1, 2**31, 2**62, -(2**62)]
ID_EDGES = ["", "a" * 64, "a" * 65, "a b", "é", "x\n", "vehicle-0", "ok-id", "\x7f", "~!", "goal"]
STATUS_EDGES = ["NOMINAL", OperationalStatus.DISABLED, list(EntityKind)[-1], None, 1]


@pytest.fixture(scope="module")
def kernel_parts():
    cfg = load_config(None).override({"entities": 12, "logistics.interdiction_rate": 0.5})
    kernel = EnvironmentLogicKernel(cfg, 5, backend="kinematic", stop_at_outcome=False)
    kernel.reset()
    for _ in range(40):
        kernel.step()
    snap = kernel.constraints.snapshot()
    fields = {
        "scenario_id": kernel.config.scenario_id,
        "tick": kernel.tick,
        "sim_time_s": float(kernel.tick * kernel.dt_s),
        "world_bounds": kernel.bounds,
        "environment": kernel._environment(kernel.tick),
        "constraints": ActiveConstraints(
            interdiction_rate=float(snap.interdiction_p),
            latency_ticks=int(snap.latency_ticks),
            fuel_leak_pct_per_tick=float(snap.fuel_leak_pct_per_tick),
            speed_limit_factor=float(snap.speed_limit_factor),
        ),
    }
    cols = entity_columns(kernel.states, kernel.logistics, kernel.bounds)
    yield cols, (kernel._goal_entity,), fields
    kernel.close()


def _verdict(fn):
    try:
        msg, data = fn()
    except IcdParseError as exc:
        return ("refused", exc.reason, str(exc))
    return ("accepted", data, msg)


def _mutate(cols, rng: random.Random):
    """One to three random edits of a copy of ``cols``."""
    out = dataclasses.replace(
        cols,
        ids=list(cols.ids),
        status=list(cols.status),
        **{
            f: getattr(cols, f).copy()
            for f in ("position", "quat", "velocity", "fuel", "ammo", "speed", "slope", "heading")
        },
    )
    n = len(cols.ids)
    for _ in range(rng.randint(1, 3)):
        i = rng.randrange(n)
        what = rng.choice(["float", "vector", "ammo", "id", "status", "dup", "quat", "bounds"])
        if what == "float":
            name = rng.choice(["fuel", "speed", "slope", "heading"])
            getattr(out, name)[i] = rng.choice(FLOAT_EDGES)
        elif what == "vector":
            name = rng.choice(["position", "quat", "velocity"])
            arr = getattr(out, name)
            arr[i, rng.randrange(arr.shape[1])] = rng.choice(FLOAT_EDGES)
        elif what == "ammo":
            out.ammo[i] = rng.choice(INT_EDGES)
        elif what == "id":
            out.ids[i] = rng.choice(ID_EDGES)
        elif what == "status":
            out.status[i] = rng.choice(STATUS_EDGES)
        elif what == "dup":
            out.ids[i] = out.ids[(i + 1) % n]
        elif what == "quat":
            out.quat[i] = out.quat[i] * rng.choice([1.01, 0.5, 1.0 + 1e-9, 0.0, -1.0])
        else:
            out.position[i, rng.randrange(3)] += rng.choice([1e4, -1e4, 1e-9])
    if rng.random() < 0.1:  # a column of another dtype
        name = rng.choice(["fuel", "speed", "position", "ammo", "heading"])
        dtype = rng.choice([np.float32, np.int64, np.float64, object])
        with np.errstate(invalid="ignore", over="ignore"):  # NaN or 1e308 to int or float32
            setattr(out, name, getattr(out, name).astype(dtype))
    if rng.random() < 0.05:  # or of another shape
        name = rng.choice(["position", "quat", "velocity"])
        arr = getattr(out, name)
        setattr(out, name, arr[:, :-1] if rng.random() < 0.5 else arr.ravel()[: len(arr)])
    return out


@pytest.fixture(autouse=True)
def column_path_for_every_size(monkeypatch):
    monkeypatch.setattr(manifest_module, "COLUMN_CHECK_MIN_ENTITIES", 0)


def test_unmutated_columns_take_the_column_path_and_give_seals_bytes(kernel_parts, monkeypatch):
    cols, extra, fields = kernel_parts
    assert icd_fast.items_valid(ScenarioManifest, "entities", cols.fields())
    struct = manifest_struct(cols, extra, **fields)
    ref_msg, ref_data = icd_fast.seal(struct)

    def no_decoding(_msg):
        raise AssertionError("the entities were decoded again")

    monkeypatch.setattr(icd_fast, "seal", no_decoding)
    msg, data = fast_manifest(cols, extra, **fields)
    assert data == ref_data and msg == ref_msg
    assert icd_fast.decode(ScenarioManifest, data) == msg


def test_mutated_columns_give_the_decoders_verdict(kernel_parts):
    cols, extra, fields = kernel_parts
    rng = random.Random(20261219)
    accepted_by_columns = refused = 0
    for _ in range(3000):
        mutated = _mutate(cols, rng)
        try:
            struct = manifest_struct(mutated, extra, **fields)
        except (TypeError, ValueError):
            continue  # a column no struct can be made from (e.g. a ragged shape)
        want = _verdict(lambda s=struct: icd_fast.seal(s))
        got = _verdict(lambda m=mutated: fast_manifest(m, extra, **fields))
        assert got == want
        refused += want[0] == "refused"
        if icd_fast.items_valid(ScenarioManifest, "entities", mutated.fields()):
            # never sure of what the decoder refuses: every per-entity field rule holds (the
            # rules across entities are the manifest's own, run by seal_items)
            items = msgspec.json.encode(struct.entities)
            assert msgspec.json.decode(items, type=ENTITIES, strict=True) == struct.entities
            accepted_by_columns += 1
    # both paths were exercised
    assert accepted_by_columns > 200 and refused > 1000


def test_items_valid_reads_the_rules_from_the_struct():
    def valid(columns):
        return icd_fast.items_valid(ScenarioManifest, "entities", columns)

    assert valid({"fuel_pct": np.array([0.0, 100.0]), "heading_deg": np.array([0.0, 359.9])})
    assert not valid({"fuel_pct": np.array([100.5])})
    assert not valid({"heading_deg": np.array([360.0])})
    assert not valid({"speed_mps": np.array([np.nan])})
    assert not valid({"colour": ["red"]})
    assert not valid({"fuel_pct": [50.0]})  # a list: not sure, the bytes decide
    assert not icd_fast.items_valid(ScenarioManifest, "world_bounds", {})  # not a list of items


def _python_rows(st, b):
    """A vehicle's manifest fields as the kernel wrote them one at a time in Python (the
    oracle of the compiled ``physical_block`` and ``heading_deg``)."""
    p = st.position_m
    pos = (
        min(max(float(p[0]), b.x_min_m), b.x_max_m),
        min(max(float(p[1]), b.y_min_m), b.y_max_m),
        min(max(float(p[2]), b.z_min_m), b.z_max_m),
    )
    speed, slope = float(abs(st.speed_mps)), float(min(max(st.slope_deg, 0.0), 90.0))
    heading = float((90.0 - math.degrees(st.yaw_rad)) % 360.0) % 360.0
    return (*pos, *st.quat_wxyz, *st.velocity_mps, speed, slope, heading)


def test_physical_rows_are_the_python_fields_bit_for_bit():
    """The compiled rows of the physical vehicles (from a backend's state rows, or gathered
    from its VehicleStates) equal the Python fields: random and edge positions, quaternions,
    speeds and slopes, NaN and signed zeros included."""
    from mjtestbed.icd import WorldBounds
    from mjtestbed.kernel.backends import VehicleState, VehicleStates, state_rows
    from mjtestbed.kernel.compiled import physical_block
    from mjtestbed.kernel.manifest import _bounds_columns

    rng = np.random.default_rng(3)
    bounds = WorldBounds(x_min_m=-50.0, x_max_m=50.0, y_min_m=-40.0, y_max_m=40.0,
                         z_min_m=-5.0, z_max_m=30.0)  # fmt: skip
    edges = np.array(FLOAT_EDGES)
    n = 4000
    values = rng.normal(0.0, 60.0, (n, 12))
    values[:, 3:7] = rng.normal(0.0, 1.0, (n, 4))
    values[:, 3:7] /= np.linalg.norm(values[:, 3:7], axis=1, keepdims=True)
    pick = rng.random((n, 12)) < 0.08
    values[pick] = rng.choice(edges, int(pick.sum()))
    values[: n // 8, 3:7] = rng.choice([0.0, -0.0, 1.0, -1.0], (n // 8, 4))  # yaw's edge cases
    states = VehicleStates(
        VehicleState(tuple(r[0:3]), tuple(r[3:7]), tuple(r[7:10]), r[10], r[11])
        for r in values.tolist()
    )
    want = np.array([_python_rows(st, bounds) for st in states])
    lo, hi = _bounds_columns(bounds)
    for rows in (state_rows(states), values):  # gathered; a backend's own rows
        block = np.full((14, n), 7.0)
        physical_block(block, rows, lo, hi)
        got = np.delete(block, 10, axis=0).T  # every row but the fuel's
        # the same bits (signed zeros included); a NaN is a NaN (its sign bit never reaches a
        # receiver: the wire has no NaN, and the manifest's rules refuse it by name)
        nan = np.isnan(want)
        assert (np.isnan(got) == nan).all()
        assert np.array_equal(got[~nan].view(np.int64), want[~nan].view(np.int64))
        assert (block[10] == 7.0).all()  # the fuel row is the caller's
