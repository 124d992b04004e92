"""Supply-run episode wall time and real-time factor, kinematic (linear, table) and MuJoCo.

Run: ``.venv/bin/python benchmarks/episode.py [--episodes N] [--seed S]``

For each backend it runs the shipped default episode (experiments/supply_run.toml, greedy SUT)
for N seeds and prints the median wall time per episode, the ticks per second and the
real-time factor (simulated seconds per wall second). Set-up (terrain, analysis, planning and,
for MuJoCo, the scene compile and settle) is timed separately from the tick loop. As the plain
reference it also times the bare physics of the same ticks (the MuJoCo world stepped with a
constant command, the kinematic backend alone), so the ratio shows the kernel's overhead:
events, SUT, logistics and the validated manifest of every tick.

The kinematic backend runs twice: the ``linear`` model (the pre-issue-14 twin) and the
``table`` model (the calibrated twin, the default); the last line prints the table model's
episode time over the linear one's (issue 14: within 1.5x), the same seeds in the same process.
"""

from __future__ import annotations

import argparse
import statistics
import time

from mjtestbed.kernel import EnvironmentLogicKernel, load_config


def one_episode(cfg, seed: int) -> dict:
    t0 = time.perf_counter()
    k = EnvironmentLogicKernel(cfg, seed)
    k.reset()
    t1 = time.perf_counter()
    while not k.done:
        k.step()
    t2 = time.perf_counter()
    ticks = k.tick
    k.close()
    return {
        "setup_s": t1 - t0,
        "loop_s": t2 - t1,
        "wall_s": t2 - t0,
        "ticks": ticks,
        "sim_s": ticks * cfg.dt_s,
        "outcome": k.outcome.value,
    }


def bare_physics(cfg, seed: int, ticks: int) -> float:
    """Seconds to step the backend alone for ``ticks`` ticks at a constant command."""
    k = EnvironmentLogicKernel(cfg, seed)
    sc = k.scenario
    k.backend.reset([(sc.start_xy[0], sc.start_xy[1], sc.start_yaw_rad)])
    t0 = time.perf_counter()
    for _ in range(ticks):
        k.backend.step([(2.0, 0.2)])
    dt = time.perf_counter() - t0
    k.close()
    return dt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-mujoco", action="store_true", help="Time the kinematic models only.")
    args = ap.parse_args()
    base = load_config(None)
    t = base.terrain
    name = t.preset or (t.procedural.name if t.procedural is not None else t.file)
    print(
        f"default episode: {name} {t.size}x{t.size} "
        f"@ 1 m, physics cell {base.terrain.physics_cell_size_m} m, "
        f"{base.mission.control_rate_hz:g} Hz ticks, greedy SUT"
    )
    header = (
        f"{'backend':<10} {'episode wall s':>14} {'setup s':>8} {'ticks':>6} {'ticks/s':>8} "
        f"{'RTF (loop)':>10} {'RTF (episode)':>13} {'bare physics RTF':>16} {'overhead':>8}"
    )
    print(header)
    walls = {}
    for backend, updates in (
        ("kin-linear", {"backend": "kinematic", "vehicle.kinematic_model": "linear"}),
        ("kin-table", {"backend": "kinematic", "vehicle.kinematic_model": "table"}),
        ("mujoco", {"backend": "mujoco"}),
    ):
        if backend == "mujoco" and args.no_mujoco:
            continue
        cfg = base.override(updates)
        one_episode(cfg, args.seed)  # warm-up: imports, table load, numba caches
        runs = [one_episode(cfg, args.seed + i) for i in range(args.episodes)]
        wall = statistics.median(r["wall_s"] for r in runs)
        setup = statistics.median(r["setup_s"] for r in runs)
        ticks = sum(r["ticks"] for r in runs)
        loop = sum(r["loop_s"] for r in runs)
        sim = sum(r["sim_s"] for r in runs)
        total = sum(r["wall_s"] for r in runs)
        bare = bare_physics(cfg, args.seed, 300)
        bare_rtf = 300 * cfg.dt_s / bare
        loop_rtf = sim / loop
        print(
            f"{backend:<10} {wall:>14.3f} {setup:>8.3f} {ticks / len(runs):>6.0f} "
            f"{ticks / loop:>8.0f} {loop_rtf:>10.1f} {sim / total:>13.1f} {bare_rtf:>16.1f} "
            f"{bare_rtf / loop_rtf:>7.2f}x"
        )
        print("           outcomes:", ", ".join(r["outcome"] for r in runs))
        walls[backend] = total / len(runs)
    ratio = walls["kin-table"] / walls["kin-linear"]
    print(
        f"kinematic table / linear mean episode wall time: {ratio:.2f}x "
        f"({walls['kin-table']:.3f} s vs {walls['kin-linear']:.3f} s; goal <= 1.5x)"
    )


if __name__ == "__main__":
    main()
