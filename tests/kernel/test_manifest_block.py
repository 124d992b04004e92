"""The SIL manifest's float columns as one block: checked at once, the decoder's verdict still.

``kernel.manifest.entity_columns`` makes every float field of the entities a view of one
``(14, n)`` array (``EntityColumns.block``, rows ``BLOCK_ROWS``), which ``fast_manifest`` hands
to ``icd_fast.seal_columns`` as one column (the per-entity bounds on its rows at once, the
world bounds and unit quaternions reusing what that found). These tests mutate real kernel
blocks thousands of times, as ``test_manifest_columns.py`` mutates separate columns, and
require ``icd_fast.seal``'s result: the same bytes when accepted, the same reason and message
when not.
"""

from __future__ import annotations

import random

import numpy as np
import pytest
from pydantic import ValidationError
from wire_edges import FLOAT_EDGES

import mjtestbed.kernel.manifest as manifest_module
from mjtestbed.enums import OperationalStatus
from mjtestbed.icd import IcdParseError, ScenarioManifest
from mjtestbed.icd import fast as icd_fast
from mjtestbed.kernel import load_config
from mjtestbed.kernel.kernel import EnvironmentLogicKernel
from mjtestbed.kernel.manifest import BLOCK_ROWS, entity_columns, fast_manifest, manifest_struct


@pytest.fixture(scope="module")
def kernel():
    cfg = load_config(None).override(
        {"entities": 12, "physical_followers": 2, "logistics.interdiction_rate": 0.5}
    )
    kernel = EnvironmentLogicKernel(
        cfg, 5, backend="kinematic", stop_at_outcome=False, fast_manifest=True
    )
    kernel.reset()
    for _ in range(40):
        kernel.step()
    yield kernel
    kernel.close()


@pytest.fixture(autouse=True)
def column_path_for_every_size(monkeypatch):
    monkeypatch.setattr(manifest_module, "COLUMN_CHECK_MIN_ENTITIES", 0)


def _parts(kernel):
    fields = {
        "scenario_id": kernel.config.scenario_id,
        "tick": kernel.tick,
        "sim_time_s": float(kernel.tick * kernel.dt_s),
        "world_bounds": kernel.bounds,
        "environment": kernel._environment(kernel.tick),
        "constraints": kernel._active_constraints(),
    }
    return entity_columns(kernel.states, kernel.logistics, kernel.bounds), fields


def _verdict(fn):
    try:
        msg, data = fn()
    except IcdParseError as exc:
        return ("refused", exc.reason, str(exc))
    return ("accepted", data, msg)


def test_the_block_holds_the_columns_and_their_python_values(kernel):
    cols, _ = _parts(kernel)
    assert cols.block is not None and cols.block.shape == (14, len(cols.ids))
    assert all(np.shares_memory(a, cols.block) for a in (cols.position, cols.quat, cols.fuel))
    rows = list(cols.rows())
    assert [r[2] for r in rows] == [tuple(p) for p in cols.position.tolist()]
    assert [r[3] for r in rows] == [tuple(q) for q in cols.quat.tolist()]
    assert [r[4] for r in rows] == [tuple(v) for v in cols.velocity.tolist()]
    assert [r[8] for r in rows] == cols.speed.tolist()
    assert [r[9] for r in rows] == cols.slope.tolist()
    assert [r[10] for r in rows] == cols.heading.tolist()
    again = _parts(kernel)[0]  # the same places: the followers' positions are the last ones
    assert again.position_rows[-1] is cols.position_rows[-1]
    assert repr(list(again.rows())) == repr(rows)  # signed zeros included
    assert cols.fields()[BLOCK_ROWS] is cols.block


def test_the_block_gives_the_bytes_of_the_separate_columns(kernel, monkeypatch):
    cols, fields = _parts(kernel)
    extra = (kernel._goal_entity,)
    ref = icd_fast.seal(manifest_struct(cols, extra, **fields))

    def no_decoding(_msg):
        raise AssertionError("the entities were decoded again")

    monkeypatch.setattr(icd_fast, "seal", no_decoding)
    msg, data = fast_manifest(cols, extra, **fields)
    assert (msg, data) == ref
    assert kernel.manifest_bytes is not None


def _mutate(cols, rng: random.Random) -> None:
    """One to three random edits of the block (the rows then come from it), ids, status or
    ammo, in place."""
    for kept in ("quat", "heading", "position", "slope", "velocity", "speed"):
        setattr(cols, f"{kept}_rows", None)
    n = len(cols.ids)
    for _ in range(rng.randint(1, 3)):
        i = rng.randrange(n)
        what = rng.choice(["float", "float", "ammo", "id", "status", "dup", "quat", "bounds"])
        if what == "float":
            cols.block[rng.randrange(14), i] = rng.choice(FLOAT_EDGES)
        elif what == "ammo":
            cols.ammo[i] = rng.choice([-1, 0, 1, 2**62])
        elif what == "id":
            cols.ids[i] = rng.choice(["", "a" * 65, "a b", "é", "goal", "vehicle-0"])
        elif what == "status":
            cols.status[i] = rng.choice(["NOMINAL", OperationalStatus.DISABLED, None])
        elif what == "dup":
            cols.ids[i] = cols.ids[(i + 1) % n]
        elif what == "quat":
            cols.quat[i] = cols.quat[i] * rng.choice([1.01, 0.999, 0.5, 1.0 + 1e-9, 0.0, -1.0])
        else:
            cols.position[i, rng.randrange(3)] += rng.choice([1e4, -1e4, 1e-9, -1e-9])


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "numpy"])
def test_mutated_blocks_give_the_decoders_verdict(kernel, compiled, monkeypatch):
    if not compiled:  # the checks' numpy form (where numba is missing) decides the same
        monkeypatch.setattr(icd_fast, "_COMPILED", [None])
    extra = (kernel._goal_entity,)
    _, fields = _parts(kernel)
    rng = random.Random(20261225)
    accepted = refused = 0
    for _ in range(2000):
        cols = _parts(kernel)[0]
        cols.ids = list(cols.ids)
        _mutate(cols, rng)
        want = _verdict(lambda c=cols: icd_fast.seal(manifest_struct(c, extra, **fields)))
        got = _verdict(lambda c=cols: fast_manifest(c, extra, **fields))
        assert got == want
        accepted += want[0] == "accepted"
        refused += want[0] == "refused"
    assert accepted > 200 and refused > 1000


def test_a_block_of_another_form_is_not_sure():
    def valid(columns):
        return icd_fast.items_valid(ScenarioManifest, "entities", columns)

    rows = ("fuel_pct", "heading_deg")
    assert valid({rows: np.array([[0.0, 100.0], [0.0, 359.9]])})
    assert valid({rows: np.zeros((2, 0))})
    assert not valid({rows: np.array([[0.0, 100.5], [0.0, 359.9]])})
    assert not valid({rows: np.array([[0.0, 1.0], [0.0, 360.0]])})
    assert not valid({rows: np.array([[0.0, 1.0], [0.0, np.nan]])})
    assert not valid({rows: np.zeros((3, 2))})  # a row too many
    assert not valid({rows: np.zeros((2, 2), dtype=np.float32)})
    assert not valid({rows: np.zeros(2)})
    assert not valid({("fuel_pct", "ammo"): np.zeros((2, 2))})  # ammo is no float field
    assert not valid({("fuel_pct", "fuel_pct"): np.zeros((2, 2))})
    assert not valid({("colour",): np.zeros((1, 2))})
    both = {("position_m", "fuel_pct"): np.zeros((4, 3)), "speed_mps": np.zeros(3)}
    assert valid(both)
    assert not valid({**both, "speed_mps": np.array([-1.0, 0.0, 0.0])})


@pytest.mark.parametrize("what", ["visibility_m", "fog_density"])
def test_a_bad_environment_is_the_models_error_on_both_paths(what):
    """The fast path makes the environment's struct unchecked (its bytes are checked with the
    rest); a bad one still raises the model's error first, as the models' path does."""
    errors = []
    for fast in (True, False):
        cfg = load_config(None).override({"entities": 60})
        kernel = EnvironmentLogicKernel(
            cfg, 1, backend="kinematic", stop_at_outcome=False, fast_manifest=fast
        )
        kernel.reset()
        kernel.step()
        setattr(kernel.environment, what, -1.0)
        with pytest.raises(ValidationError) as caught:
            kernel.step()
        errors.append(str(caught.value))
        kernel.close()
    assert errors[0] == errors[1] and what in errors[0]
