"""Physics benchmark: steps/s and real-time factor of the tracked vehicle(s) on the presets.

Run: ``.venv/bin/python benchmarks/physics.py [--quick] [--json]``.

One process, one thread (MuJoCo steps single-threaded). For one vehicle on the 1000 x 1000
``high_relief`` and ``rolling`` presets (1 m cells, as generated) and for ten vehicles on each,
plus one vehicle on ``rolling`` resampled to 0.4 m physics cells (as experiments/supply_run.toml),
the vehicles start on sampled MOBILITY_CORRIDOR points and drive varied speed / yaw-rate
commands (new ones every 2 s) through the same 10 Hz tick loop the kernel runs: ``advance(0.1)``
(20 sub-steps of 5 ms) then ``telemetry()``. Real-time factor = simulated s / CPU s of this
process (``time.process_time``: one core's work; the machine is shared, so wall time is shown
too). The plain reference, in the same process: the same vehicles, commands and loop on a flat
heightmap of the same size (the least contact work a vehicle can cost), so the ratio is the
price of the relief. Targets (one core): >= 25x real time for one vehicle, >= 3x for ten.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from typing import Any

import numpy as np

from mjtestbed.enums import TerrainClass
from mjtestbed.physics import PhysicsConfig, PhysicsWorld, Spawn
from mjtestbed.terrain.analysis import analyze
from mjtestbed.terrain.heightmap import Heightmap
from mjtestbed.terrain.presets import generate_preset
from mjtestbed.terrain.sampling import TerrainSampler

TICK_S = 0.1


def _spawns(hm: Heightmap, n: int, seed: int, min_gap_m: float = 25.0) -> list[Spawn]:
    """``n`` MOBILITY_CORRIDOR starts at least ``min_gap_m`` apart, random headings."""
    sampler = TerrainSampler(hm, analyze(hm), clearance_m=6.0)
    rng = np.random.default_rng(seed)
    pts = sampler.sample(50 * n, classes=(TerrainClass.MOBILITY_CORRIDOR,), rng=rng)
    chosen: list[tuple[float, float]] = []
    for x, y in zip(pts.x_m, pts.y_m, strict=True):
        if all(math.hypot(x - a, y - b) >= min_gap_m for a, b in chosen):
            chosen.append((float(x), float(y)))
        if len(chosen) == n:
            break
    headings = rng.uniform(-math.pi, math.pi, n)
    return [Spawn(x, y, float(h)) for (x, y), h in zip(chosen, headings, strict=True)]


def _drive(
    hm: Heightmap, spawns: list[Spawn], sim_s: float, seed: int, cell_m: float | None = None
) -> dict[str, Any]:
    """Build, settle, then run the 10 Hz loop for ``sim_s``; return the timings."""
    t0 = time.perf_counter()
    world = PhysicsWorld(hm, spawns, config=PhysicsConfig(physics_cell_size_m=cell_m))
    build_s = time.perf_counter() - t0
    rng = np.random.default_rng(seed)
    n_ticks = round(sim_s / TICK_S)
    ncon = []
    cpu0, wall0 = time.process_time(), time.perf_counter()
    for k in range(n_ticks):
        if k % 20 == 0:
            for i in range(world.n_vehicles):
                world.set_twist(i, float(rng.uniform(2.0, 6.0)), float(rng.uniform(-0.2, 0.2)))
        world.advance(TICK_S)
        tel = world.telemetry()
        ncon.append(world.data.ncon)
    cpu = time.process_time() - cpu0
    wall = time.perf_counter() - wall0
    steps = n_ticks * round(TICK_S / world.timestep_s)
    return {
        "vehicles": world.n_vehicles,
        "sim_s": sim_s,
        "timestep_s": world.timestep_s,
        "substeps_per_tick": round(TICK_S / world.timestep_s),
        "steps": steps,
        "cpu_s": cpu,
        "wall_s": wall,
        "steps_per_s": steps / cpu,
        "rtf": sim_s / cpu,
        "rtf_wall": sim_s / wall,
        "build_s": build_s,
        "mean_contacts": float(np.mean(ncon)),
        "immobilised": sum(t.immobilised for t in tel),
        "hull_contact_vehicles": sum(t.hull_collision_count > 0 for t in tel),
        "warnings": world.warnings(),
    }


def main() -> None:
    """Run the cases and print a table (or JSON)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="5 s runs instead of 20 s")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    sim_s = 5.0 if args.quick else 20.0
    rows = []
    for preset in ("high_relief", "rolling"):
        hm = generate_preset(preset, seed=args.seed)
        flat = Heightmap.from_array(np.zeros(hm.shape, np.float32), hm.cell_size_m)
        cases = [(1, None), (10, None)] + ([(1, 0.4)] if preset == "rolling" else [])
        for n, cell in cases:
            spawns = _spawns(hm, n, args.seed)
            res = _drive(hm, spawns, sim_s, args.seed, cell)
            ref = _drive(flat, spawns, sim_s, args.seed, cell)
            target = 25.0 if n == 1 else 3.0
            rows.append(
                {
                    "preset": preset,
                    "shape": list(hm.shape),
                    "cell_m": cell or hm.cell_size_m[0],
                    **res,
                    "target_rtf": target,
                    "meets_target": res["rtf"] >= target,
                    "reference_flat_rtf": ref["rtf"],
                    "ratio_vs_flat": res["rtf"] / ref["rtf"],
                }
            )
    if args.json:
        print(json.dumps({"cases": rows}, indent=2))
        return
    print(
        f"timestep {rows[0]['timestep_s'] * 1000:.0f} ms, {rows[0]['substeps_per_tick']} sub-steps "
        f"per 0.1 s tick, implicitfast, elliptic cones; {sim_s:.0f} s simulated per case; "
        "rtf = simulated s / CPU s (one core)"
    )
    head = (
        f"{'preset':12s} {'cell':>4s} {'veh':>3s} {'steps/s':>8s} {'rtf':>6s} {'wall':>6s} "
        f"{'target':>6s} {'flat rtf':>8s} {'vs flat':>7s} {'contacts':>8s} {'immob':>5s}"
    )
    print(head)
    for r in rows:
        ok = "ok" if r["meets_target"] else "MISS"
        print(
            f"{r['preset']:12s} {r['cell_m']:4.1f} {r['vehicles']:3d} {r['steps_per_s']:8.0f} "
            f"{r['rtf']:6.1f} {r['rtf_wall']:6.1f} {r['target_rtf']:5.0f}{ok[0]} "
            f"{r['reference_flat_rtf']:8.1f} {r['ratio_vs_flat']:7.2f} "
            f"{r['mean_contacts']:8.1f} {r['immobilised']:5d}"
        )


if __name__ == "__main__":
    main()
