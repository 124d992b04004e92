"""Today's single-vehicle results, pinned: every summary field, every manifest, every trial.

The fixture (``fixtures/single_vehicle.json``) was written by ``single_vehicle_cases.py`` from
the code before the kernel became one kernel over worlds × vehicles; a kernel change that moves
any of these values fails here, field by field.
"""

from __future__ import annotations

import json

import pytest
from single_vehicle_cases import CASES, FIXTURE, run_case

EXPECTED = json.loads(FIXTURE.read_text())


def test_the_fixture_covers_every_case():
    assert sorted(EXPECTED) == sorted(CASES)


@pytest.mark.parametrize("name", sorted(CASES))
def test_a_single_vehicle_episode_keeps_todays_value_in_every_field(name):
    got, want = run_case(name), EXPECTED[name]
    for key, value in want["summary"].items():
        assert got["summary"].get(key) == value, f"{name}: summary field {key!r} moved"
    assert got["trials"] == want["trials"], f"{name}: resupply trial outcomes moved"
    assert len(got["manifests"]) == len(want["manifests"]), f"{name}: the episode's length moved"
    pairs = zip(got["manifests"], want["manifests"], strict=True)
    first = next((t for t, (a, b) in enumerate(pairs) if a != b), None)
    assert first is None, f"{name}: the manifest of tick {first} moved"
