"""Today's single-vehicle results, pinned: every summary field, every manifest, every trial.

The fixture (``fixtures/single_vehicle.json``) was written by ``single_vehicle_cases.py`` from
the code before the kernel became one kernel over worlds × vehicles; a kernel change that moves
any of these values fails here, field by field. A MuJoCo case is exact on the CPU families
whose values the fixture holds, and close elsewhere (see ``single_vehicle_cases``).
"""

from __future__ import annotations

import json
import math

import pytest
from single_vehicle_cases import CASES, FIXTURE, is_platform_sensitive, run_case

from mjtestbed.runtime.float_platform import float_platform

EXPECTED = json.loads(FIXTURE.read_text())


def test_the_fixture_covers_every_case():
    assert sorted(EXPECTED) == sorted(CASES)


def _expected(name: str) -> tuple[dict, bool]:
    """The values a case must give on this CPU family, and whether exactly."""
    want, here = EXPECTED[name], float_platform()
    if not is_platform_sensitive(name) or want["platform"] == here:
        return want, True
    if here in want.get("by_platform", {}):
        return want["by_platform"][here], True
    return want, False


def _same(got, want, exact: bool) -> bool:
    if exact or not isinstance(want, float) or isinstance(got, bool):
        return got == want
    return isinstance(got, float) and math.isclose(got, want, rel_tol=1e-6, abs_tol=1e-9)


@pytest.mark.parametrize("name", sorted(CASES))
def test_a_single_vehicle_episode_keeps_todays_value_in_every_field(name):
    got, (want, exact) = run_case(name), _expected(name)
    for key, value in want["summary"].items():
        assert _same(got["summary"].get(key), value, exact), f"{name}: summary field {key!r} moved"
    assert got["trials"] == want["trials"], f"{name}: resupply trial outcomes moved"
    assert len(got["manifests"]) == len(want["manifests"]), f"{name}: the episode's length moved"
    if not exact:
        return  # another CPU family: its manifests' last bits are not on record
    pairs = zip(got["manifests"], want["manifests"], strict=True)
    first = next((t for t, (a, b) in enumerate(pairs) if a != b), None)
    assert first is None, f"{name}: the manifest of tick {first} moved"


def test_the_close_comparison_still_catches_a_real_move():
    assert _same(75.47116091626506, 75.47116134828107, exact=False)  # AVX-512 vs AVX2
    assert not _same(75.4712, 75.4711, exact=False)
    assert not _same(3, 4, exact=False) and not _same("ARRIVED", "STARVED", exact=False)
