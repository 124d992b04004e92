"""The kinematic backend's states keep their bits: every field of every state of every case.

The fixture (``fixtures/kinematic_states.npz``) was written by ``kinematic_cases.py`` from the
backend as it stepped each vehicle in Python; a change that moves any bit of any state of any
case (both models, soil, walls, fleets: see ``kinematic_cases``) fails here, naming the case,
the tick, the vehicle and, where the fixture holds the full values, the field.
"""

from __future__ import annotations

import numpy as np
import pytest
from kinematic_cases import CASES, FIXTURE, FLOATS, INTS, digests, kept, values

EXPECTED = np.load(FIXTURE)
COLUMNS = [f"{name}[{i}]" for name in FLOATS[:3] for i in range(3 + (name == "quat_wxyz"))]
COLUMNS += list(FLOATS[3:])


def test_the_fixture_covers_every_case():
    assert sorted({f.split(".")[0] for f in EXPECTED.files}) == sorted(CASES)


def _types_are_plain(s) -> bool:
    """Python floats, ints and bools (no numpy scalars: their repr differs)."""
    vectors = (s.position_m, s.quat_wxyz, s.velocity_mps)
    floats = [v for vec in vectors for v in vec] + [getattr(s, n) for n in FLOATS[3:]]
    return (
        all(type(vec) is tuple for vec in vectors)
        and all(type(v) is float for v in floats)
        and type(s.hull_collision_count) is type(s.wheel_contacts) is int
        and type(s.immobilised) is bool
    )


@pytest.mark.parametrize("name", sorted(CASES))
def test_every_state_of_a_kinematic_case_keeps_todays_bits(name):
    states = CASES[name]()
    assert all(_types_are_plain(s) for tick in states for s in tick)
    got = digests(states)
    want = EXPECTED[f"{name}.digests"]
    assert got.shape == want.shape, f"{name}: (ticks, vehicles) moved"
    floats, ints = values(states)
    moved = floats.view(np.uint64) != EXPECTED[f"{name}.floats"].view(np.uint64)
    if moved.any():
        k, i, f = (int(v) for v in np.argwhere(moved)[0])
        a, b = floats[k, i, f], EXPECTED[f"{name}.floats"][k, i, f]
        pytest.fail(f"{name}: tick {kept(len(states))[k]} vehicle {i} {COLUMNS[f]}: {a!r} != {b!r}")
    want_ints = EXPECTED[f"{name}.ints"]
    for k, i, f in np.argwhere(ints != want_ints)[:1]:
        pytest.fail(f"{name}: tick {kept(len(states))[k]} vehicle {i} {INTS[f]} moved")
    for k, i in np.argwhere(got != want)[:1]:
        pytest.fail(f"{name}: tick {k} vehicle {i}: a field moved (digest)")
