"""Batch physics speed: vehicle-steps per second on MuJoCo Warp against nworld, beside CPU MuJoCo.

One command on any machine (the device at hand: cuda when present, else cpu)::

    python benchmarks/batch.py                         # nworld 1, 4, ... up to the default cap
    python benchmarks/batch.py --device cuda --nworld 1 64 1024 4096 16384 --b-runs 1000
    python benchmarks/batch.py --device cpu --nworld 1 4 16 64

Every world holds the supply-run tracked vehicle on the default supply-run map, driving at
3 m/s with a per-world yaw rate, at the 5 ms physics timestep (20 sub-steps a 10 Hz tick). The
reference is the CPU MuJoCo backend (:class:`mjtestbed.physics.PhysicsWorld`, one vehicle, one
thread) measured in the same process. A vehicle-step is one vehicle advanced one 5 ms sub-step;
``warp_telemetry`` includes reading the telemetry back every tick (what the batch kernel does),
``warp_raw`` is ``mujoco_warp.step`` alone. ``--b-runs N`` also times Experiment B with N runs
per condition as one batch (``experiment b --physics warp``). ``--json FILE`` writes the table.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np


def _setup():
    from mjtestbed.kernel.config import load_config
    from mjtestbed.kernel.mujoco_backend import MujocoBackend
    from mjtestbed.kernel.scenario import build_scenario

    cfg = load_config(None)
    sc = build_scenario(cfg, 12345)
    return sc, MujocoBackend.from_config(cfg, sc)


def cpu_reference(sc, template, seconds: float) -> float:
    """Vehicle-steps/s of the CPU MuJoCo backend (one vehicle, one thread)."""
    from mjtestbed.physics import PhysicsWorld, Spawn

    world = PhysicsWorld(
        sc.heightmap,
        [Spawn(*sc.start_xy, sc.start_yaw_rad)],
        vehicle=template.vehicle,
        config=template.physics,
    )
    world.set_twist(0, 3.0, 0.1)
    world.step(20)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        world.step(20)
        n += 20
    return n / (time.perf_counter() - t0)


def warp_figures(sc, template, nworld: int, device: str, seconds: float) -> dict:
    """Vehicle-steps/s of a WarpWorld batch, with and without the per-tick telemetry read."""
    from mjtestbed.physics.warp import WarpWorld

    spawns = np.tile([*sc.start_xy, sc.start_yaw_rad], (nworld, 1))
    t0 = time.perf_counter()
    world = WarpWorld(
        [sc.heightmap], spawns, vehicle=template.vehicle, config=template.physics, device=device
    )
    build_s = time.perf_counter() - t0
    yaw = np.linspace(-0.3, 0.3, nworld)
    world.set_twist(np.full(nworld, 3.0), yaw)
    world.step(20)  # warm-up (a CUDA graph is captured here)
    ticks, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds or ticks < 1:
        world.step(20)
        world.telemetry()
        ticks += 1
    tel_rate = ticks * 20 * nworld / (time.perf_counter() - t0)
    wp, mjw = world._wp, world._mjw
    steps, t0 = 0, time.perf_counter()
    with wp.ScopedDevice(world.device):
        while time.perf_counter() - t0 < seconds or steps < 20:
            for _ in range(20):
                mjw.step(world.m, world.d)
            wp.synchronize()
            steps += 20
    raw_rate = steps * nworld / (time.perf_counter() - t0)
    return {"nworld": nworld, "build_s": build_s, "warp_telemetry": tel_rate, "warp_raw": raw_rate}


def experiment_b(runs: int) -> dict:
    """Wall time of Experiment B (``runs`` per condition) as one MuJoCo Warp batch."""
    from mjtestbed.experiments.b import b_tasks
    from mjtestbed.experiments.batch import run_tasks_warp
    from mjtestbed.experiments.config import load_experiment_config, parse_experiment_config

    cfg = load_experiment_config("b", None)
    cfg = parse_experiment_config("b", {**cfg.model_dump(mode="json"), "runs": runs})
    tasks = b_tasks(cfg, "warp")
    t0 = time.perf_counter()
    res = run_tasks_warp(tasks, progress=True, description="B on warp")
    wall = time.perf_counter() - t0
    done = sum(r["outcome"] == "COMPLETED" for r in res if r)
    return {"episodes": len(tasks), "wall_s": wall, "completed": done}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default=None, help="cpu or cuda (default: cuda when present)")
    ap.add_argument("--nworld", type=int, nargs="*", default=None, help="batch sizes to time")
    ap.add_argument("--seconds", type=float, default=3.0, help="timing window per figure, s")
    ap.add_argument("--b-runs", type=int, default=0, help="also time Experiment B, N runs")
    ap.add_argument("--json", default=None, help="write the figures to this file")
    a = ap.parse_args(argv)
    from mjtestbed.physics.warp_device import resolve_device

    device = resolve_device(a.device)
    sizes = a.nworld or (
        [1, 4, 16, 64, 256, 1024, 4096] if device.startswith("cuda") else [1, 4, 16, 64]
    )
    sc, template = _setup()
    cpu = cpu_reference(sc, template, a.seconds)
    load = os.getloadavg()[0]
    print(f"device: {device}; load average {load:.1f} on {os.cpu_count()} CPUs")
    print(f"CPU MuJoCo backend (1 vehicle, 1 thread): {cpu:,.0f} vehicle-steps/s")
    print(f"{'nworld':>7} {'build s':>8} {'warp+telemetry':>15} {'warp raw':>12} {'vs CPU':>7}")
    rows = []
    for n in sizes:
        r = warp_figures(sc, template, n, device, a.seconds)
        r["ratio_vs_cpu"] = r["warp_telemetry"] / cpu
        rows.append(r)
        print(
            f"{n:>7} {r['build_s']:>8.1f} {r['warp_telemetry']:>15,.0f} {r['warp_raw']:>12,.0f}"
            f" {r['ratio_vs_cpu']:>6.2f}x",
            flush=True,
        )
    cross = next((r["nworld"] for r in rows if r["warp_telemetry"] >= cpu), None)
    print(
        f"crossover: warp beats one CPU MuJoCo thread from nworld={cross}"
        if cross is not None
        else f"crossover: none up to nworld={sizes[-1]} on {device}"
    )
    out = {"device": device, "load": load, "cpu_vehicle_steps_per_s": cpu, "rows": rows,
           "crossover_nworld": cross}  # fmt: skip
    if a.b_runs:
        out["experiment_b"] = experiment_b(a.b_runs)
        b = out["experiment_b"]
        print(f"Experiment B, {b['episodes']} episodes as one batch: {b['wall_s']:.1f} s wall")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
