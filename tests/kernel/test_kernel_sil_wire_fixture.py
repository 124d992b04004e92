"""The live session's wire, pinned: every tick's manifest bytes and the kernel's summary.

The fixture (``fixtures/sil_wire.json``) was written by ``sil_wire_cases.py`` before the SIL hot
path was cut (issue 33: reused buffers, cached columns and message parts); any change of the
manifest's bytes, at 101 or 1001 entities, with followers running dry, physical followers, a
fleet or a rendezvous, fails here at the first tick that moved.
"""

from __future__ import annotations

import json

import pytest
from sil_wire_cases import CASES, FIXTURE, run_case

EXPECTED = json.loads(FIXTURE.read_text())


def test_the_fixture_covers_every_case():
    assert sorted(EXPECTED) == sorted(CASES)


@pytest.mark.parametrize("name", sorted(CASES))
def test_a_live_session_sends_todays_bytes_every_tick(name):
    got, want = run_case(name), EXPECTED[name]
    assert len(got["manifests"]) == len(want["manifests"])
    pairs = zip(got["manifests"], want["manifests"], strict=True)
    first = next((t for t, (a, b) in enumerate(pairs) if a != b), None)
    assert first is None, f"{name}: the manifest bytes of tick {first} moved"
    assert got["summary"] == want["summary"], f"{name}: the kernel's summary moved"
