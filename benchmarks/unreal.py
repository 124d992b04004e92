"""C++ core of the Unreal plugin: parse + ICD validation of a 100-entity manifest, mirror update
and a render pass, beside the Python reference (``json.loads`` and pydantic ``parse_manifest``
on the same bytes, in this process).

Run: ``.venv/bin/python benchmarks/unreal.py`` (builds ``unreal_plugin/core/build`` if needed).
"""

from __future__ import annotations

import json
import statistics
import subprocess
import time
from pathlib import Path

from mjtestbed.icd import parse_manifest

REPO = Path(__file__).resolve().parents[1]
CORE = REPO / "unreal_plugin" / "core"
BUILD = CORE / "build"
MIRROR = BUILD / "mjtestbed_mirror"
EXAMPLE = REPO / "bridge" / "examples" / "scenario_manifest_100.json"


def _median_us(fn, reps: int = 15, batch: int = 50) -> float:
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        for _ in range(batch):
            fn()
        times.append((time.perf_counter() - t0) / batch * 1e6)
    return statistics.median(times)


def main() -> None:
    if not MIRROR.exists():
        subprocess.run(["cmake", "-S", str(CORE), "-B", str(BUILD)], check=True)
        subprocess.run(["cmake", "--build", str(BUILD), "-j2"], check=True)
    cpp = json.loads(
        subprocess.run(
            [str(MIRROR), "bench", str(EXAMPLE)], check=True, capture_output=True, text=True
        ).stdout
    )
    wire = json.dumps(json.loads(EXAMPLE.read_text()), separators=(",", ":")).encode()
    py_json = _median_us(lambda: json.loads(wire))
    py_full = _median_us(lambda: parse_manifest(wire))
    print(f"manifest: {cpp['entities']} entities, {cpp['bytes']:,} bytes (compact wire JSON)")
    print(f"{'step':<38}{'C++ core':>12}{'Python':>12}{'ratio':>8}")
    rows = [
        ("JSON parse", cpp["json_parse_us"], py_json),
        ("parse + ICD validation", cpp["parse_validate_us"], py_full),
    ]
    for name, c, p in rows:
        print(f"{name:<38}{c:>10.1f}us{p:>10.1f}us{p / c:>7.2f}x")
    print(f"{'EntityMirror.apply (100 buffers)':<38}{cpp['mirror_apply_us']:>10.1f}us")
    print(f"{'render pass (sample 100 entities)':<38}{cpp['render_all_entities_us']:>10.1f}us")
    print("Python reference: json.loads (C accelerated) and pydantic parse_manifest (Rust core).")


if __name__ == "__main__":
    main()
