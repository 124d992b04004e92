"""Single-vehicle episodes whose every output is pinned: today's results as a fixture.

Each case is a config (the shipped supply run plus overrides) and a seed. What is pinned per
case is the episode summary (every field), the SHA-256 of every tick's manifest JSON in order,
and the SUT's resupply trial outcomes in order. ``python tests/kernel/single_vehicle_cases.py``
rewrites ``fixtures/single_vehicle.json`` from the code as it is; do that only when a result is
meant to move, and say so in the commit.

MuJoCo's arithmetic differs in the last bits between CPU families (see
:mod:`mjtestbed.runtime.float_platform`), so a MuJoCo case's exact values hold for the CPU family
in its ``platform``; another family's exact values live under
``by_platform``, and where none is recorded the test compares the summary within a relative
1e-6 and the episode's length and trials exactly. The kinematic cases are exact everywhere.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path
from typing import Any

from mjtestbed.runtime.float_platform import float_platform

FIXTURE = Path(__file__).with_name("fixtures") / "single_vehicle.json"
AVX512_PLATFORM = "x86_64/avx512f"
"""Where the fixture's first MuJoCo values were written (the session that wrote it)."""


def is_platform_sensitive(name: str) -> bool:
    """Whether a case's exact values depend on the CPU family (it runs MuJoCo)."""
    return CASES[name][0].get("backend") == "mujoco"


_KIN = {"backend": "kinematic"}
CASES: dict[str, tuple[dict[str, Any], int]] = {
    "kinematic_permissive": ({**_KIN, "logistics.interdiction_rate": 0.0}, 3),
    "kinematic_contested": ({**_KIN, "logistics.interdiction_rate": 0.4}, 4694245413237151),
    "kinematic_contested_2": ({**_KIN, "logistics.interdiction_rate": 0.4}, 2234431761244372),
    "risk_aware_contested": (
        {**_KIN, "sut": "risk_aware", "logistics.interdiction_rate": 0.4},
        4694245413237151,
    ),
    "direct": ({**_KIN, "sut": "direct"}, 5),
    "linear_twin": ({**_KIN, "vehicle.kinematic_model": "linear"}, 7),
    "popup_threat": (
        {**_KIN, "events": [{"tick": 40, "event_type": "POPUP_THREAT", "payload": {}}]},
        11,
    ),
    "hybrid_profile": ({**_KIN, "logistics.profile": "hybrid_electric"}, 12),
    "partial_observability": ({**_KIN, "sensing.partial_observability": True, "entities": 4}, 13),
    "trail_convoy": ({**_KIN, "entities": 6, "logistics.interdiction_rate": 0.4}, 14),
    "mujoco_short": ({"backend": "mujoco", "mission.max_ticks": 120}, 3),
    "mujoco_physical_followers": (
        {"backend": "mujoco", "entities": 3, "physical_followers": 1, "mission.max_ticks": 80},
        15,
    ),
}


def run_case(name: str) -> dict[str, Any]:
    """Run one case with today's code: its summary, manifest digests and trial outcomes."""
    from mjtestbed.kernel import run_episode
    from mjtestbed.kernel.config import load_config

    overrides, seed = CASES[name]
    digests: list[str] = []
    trials: list[str] = []

    def on_tick(rec: Any) -> None:
        digests.append(hashlib.sha256(rec.manifest.model_dump_json().encode()).hexdigest()[:16])
        trials.extend(
            f"{e.entity_id}:{e.outcome.value}"
            for e in rec.services
            if e.kind == "SERVICE" and e.outcome is not None
        )

    summary = run_episode(load_config(None).override(overrides), seed, on_tick=on_tick)
    return {"summary": summary.to_dict(), "manifests": digests, "trials": trials}


def main() -> int:
    """Rewrite the fixture; a MuJoCo case of another CPU family goes under its ``by_platform``."""
    here = float_platform()
    old = json.loads(FIXTURE.read_text()) if FIXTURE.is_file() else {}
    out = {}
    for name in CASES:
        got = run_case(name)
        if not is_platform_sensitive(name):
            out[name] = got
            continue
        case = dict(old.get(name, {}))
        if case.get("platform", here) == here:
            case.update(got, platform=here)
        else:
            case.setdefault("by_platform", {})[here] = got
        out[name] = case
    FIXTURE.parent.mkdir(exist_ok=True)
    FIXTURE.write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
    print(f"wrote {FIXTURE} ({len(out)} cases; MuJoCo's on {here})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
