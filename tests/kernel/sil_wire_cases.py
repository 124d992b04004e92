"""Live-session manifests whose every wire byte is pinned: today's bytes as a fixture.

Each case is a config (a shipped one plus overrides), a seed, a tick count and the manifest
path (``fast``: the :mod:`mjtestbed.icd.fast` struct and its validated wire bytes, what
``mjtestbed sil`` sends; ``pydantic``: the model, what an episode records). The kernel runs as a
live session runs it (``stop_at_outcome=False``, kinematic physics). What is pinned per case is
the SHA-256 of every tick's wire bytes in order (``kernel.manifest_bytes`` for ``fast``, the
model's JSON for ``pydantic``) and the kernel's summary fields at the end.

The cases cover what the SIL hot path does differently: 13 to 1001 entities (on both sides of
``COLUMN_CHECK_MIN_ENTITIES``), followers running dry (their columns stopped where they were),
denials, latency deliveries and status changes, physical followers next to kinematic ones, a
fleet with trails and a rendezvous episode with depots.

``python tests/kernel/sil_wire_cases.py`` rewrites ``fixtures/sil_wire.json`` from the code as
it is; do that only when the wire is meant to change, and say so in the commit.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path
from typing import Any

FIXTURE = Path(__file__).with_name("fixtures") / "sil_wire.json"
ROOT = Path(__file__).resolve().parents[2]

_LIVE = {"mission.control_rate_hz": 60.0, "mission.max_ticks": 10**9}
CASES: dict[str, tuple[str | None, dict[str, Any], int, int, str]] = {
    # name: (config file under the repository or None, overrides, seed, ticks, manifest path)
    "convoy_101": (None, {**_LIVE, "entities": 100}, 0, 240, "fast"),
    "convoy_1001": (None, {**_LIVE, "entities": 1000}, 1, 40, "fast"),
    "convoy_running_dry": (
        None,
        {
            **_LIVE,
            "entities": 30,
            "logistics.initial_fuel_pct": 12.0,
            "logistics.idle_burn_pct_per_tick": 0.02,
            "logistics.interdiction_rate": 0.9,
        },
        2,
        600,
        "fast",
    ),
    "convoy_running_dry_250": (
        None,
        {
            **_LIVE,
            "entities": 250,
            "logistics.initial_fuel_pct": 12.0,
            "logistics.idle_burn_pct_per_tick": 0.02,
            "logistics.interdiction_rate": 0.9,
        },
        3,
        500,
        "fast",
    ),
    "physical_followers": (
        None,
        {**_LIVE, "entities": 12, "physical_followers": 3},
        4,
        200,
        "fast",
    ),
    "convoy_pydantic": (None, {**_LIVE, "entities": 40}, 5, 150, "pydantic"),
    "fleet_convoy": ("experiments/fleet_convoy.toml", {}, 6, 150, "fast"),
    "rendezvous": ("experiments/rendezvous_default.toml", {}, 7, 150, "fast"),
}


def run_case(name: str) -> dict[str, Any]:
    """Run one case with today's code: its wire digests and the kernel's summary fields."""
    from mjtestbed.kernel import load_config
    from mjtestbed.kernel.kernel import EnvironmentLogicKernel

    path, overrides, seed, ticks, how = CASES[name]
    cfg = load_config(ROOT / path if path else None).override(overrides)
    fast = how == "fast"
    kernel = EnvironmentLogicKernel(
        cfg, seed, backend="kinematic", stop_at_outcome=False, fast_manifest=fast
    )

    def wire() -> bytes:
        if fast:
            assert kernel.manifest_bytes is not None
            return kernel.manifest_bytes
        return kernel.manifest.model_dump_json().encode()  # type: ignore[union-attr]

    digests = []
    try:
        kernel.reset()
        digests.append(hashlib.sha256(wire()).hexdigest()[:16])
        for _ in range(ticks):
            kernel.step()
            digests.append(hashlib.sha256(wire()).hexdigest()[:16])
        summary = json.loads(json.dumps(kernel.summary_fields(), default=str))
    finally:
        kernel.close()
    return {"manifests": digests, "summary": summary}


def main() -> int:
    """Rewrite the fixture from the code as it is."""
    out = {name: run_case(name) for name in CASES}
    FIXTURE.parent.mkdir(exist_ok=True)
    FIXTURE.write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
    print(f"wrote {FIXTURE} ({len(out)} cases)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
