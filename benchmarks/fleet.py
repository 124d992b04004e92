"""Fleets of physical vehicles: per-vehicle cost, real-time factor, and a convoy's gaps.

Prints, for this machine now (its speed beside every figure):

- **MuJoCo scaling**: CPU per vehicle-tick of a fleet of 1 and of N vehicles in one model, one
  process, one core, and their ratio (goal: N=50 within 1.3x of 1);
- **real time**: a 10-vehicle MuJoCo fleet on ``high_relief``, simulated seconds per CPU
  second (goal: >= 5);
- **kinematic**: the kernel's CPU per tick for N independent kinematic vehicles (the SIL
  manifest codec included) against the 60 Hz period (goal: <= 25 % at 1000);
- **convoy**: an M-vehicle MuJoCo convoy (a lead and followers): vehicle-to-vehicle hull
  contacts and the gaps between consecutive vehicles against the set spacing (goal: 0
  contacts, gaps within +-20 %).

    python benchmarks/fleet.py            # the full run (minutes)
    python benchmarks/fleet.py --quick    # tiny sizes: proves it prints its figures
"""

from __future__ import annotations

import argparse
import itertools
import math
import time

from machine import python_loop_s

from mjtestbed.errors import ConfigError, SamplingError
from mjtestbed.kernel import EnvironmentLogicKernel
from mjtestbed.kernel.config import load_config


def fleet_config(n: int, backend: str, preset: str | None = None):
    units = [{"id": f"u{i:03d}", "spawn": "sampled", "goal": "sampled"} for i in range(n)]
    cfg = load_config(None)
    if preset is not None:  # a shipped preset instead of the supply run's inline terrain
        terrain = cfg.terrain.model_copy(update={"procedural": None, "preset": preset})
        cfg = cfg.model_copy(update={"terrain": terrain})
    return cfg.override({"backend": backend, "fleet.units": units, "mission.max_ticks": 10**6})


def first_world(cfg, *, fast: bool = False) -> EnvironmentLogicKernel:
    """The kernel of the first seed from 1 whose terrain admits the fleet's starts and goals
    (a high_relief map often has no corridor long enough for a supply run)."""
    for seed in range(1, 50):
        try:
            return EnvironmentLogicKernel(cfg, seed, fast_manifest=fast)
        except (SamplingError, ConfigError):
            continue
    raise SystemExit("no seed in 1..49 admits this fleet")


def cpu_per_tick(cfg, ticks: int, *, fast: bool = False) -> float:
    """CPU seconds per tick of ``ticks`` ticks after reset (this thread)."""
    k = first_world(cfg, fast=fast)
    k.reset()
    t = time.thread_time()
    for _ in range(ticks):
        if k.done:
            break
        k.step()
    per = (time.thread_time() - t) / max(1, k.tick)
    k.close()
    return per


def mujoco_scaling(n: int, ticks: int) -> None:
    one = cpu_per_tick(fleet_config(1, "mujoco"), ticks)
    many = cpu_per_tick(fleet_config(n, "mujoco"), ticks)
    print(
        f"mujoco scaling: {1e3 * one:.2f} ms per vehicle-tick at 1, "
        f"{1e3 * many / n:.2f} ms at {n}; ratio {many / n / one:.2f} (goal <= 1.3)"
    )


def real_time(n: int, ticks: int) -> None:
    cfg = fleet_config(n, "mujoco", preset="high_relief")
    per = cpu_per_tick(cfg, ticks)
    print(
        f"real time: {n} MuJoCo vehicles on high_relief, {1e3 * per:.1f} ms CPU per "
        f"{1e3 * cfg.dt_s:.0f} ms tick: x{cfg.dt_s / per:.1f} real time (goal >= 5)"
    )


def kinematic(n: int, ticks: int) -> None:
    period = 1.0 / 60.0
    per = cpu_per_tick(fleet_config(n, "kinematic"), ticks, fast=True)
    print(
        f"kinematic: {n} vehicles, {1e3 * per:.2f} ms CPU per tick = {100 * per / period:.0f} % "
        f"of the 60 Hz period ({1e3 * period:.1f} ms; goal <= 25 % at 1000)"
    )


def convoy(m: int, max_ticks: int, route_m: float | None = None) -> None:
    """An ``m``-vehicle MuJoCo convoy; with ``route_m``, on a ``rolling`` map wide enough for a
    start and goal ``route_m`` apart (else the supply run's terrain)."""
    units = [{"id": "u000"}] + [
        {"id": f"u{i:03d}", "role": "follower", "follow": "u000"} for i in range(1, m)
    ]
    cfg = load_config(None)
    if route_m is not None:
        size = int(route_m / 0.8)
        terrain = cfg.terrain.model_copy(update={"procedural": None, "preset": "rolling"})
        cfg = cfg.model_copy(update={"terrain": terrain}).override(
            # the paged MuJoCo window must hold the whole column (10 x 15 m) and its margins
            {
                "terrain.size": size,
                "mission.min_distance_m": route_m,
                "terrain.physics_window_posts": 1024,
            }
        )
    cfg = cfg.override({"backend": "mujoco", "fleet.units": units, "mission.max_ticks": max_ticks})
    spacing = cfg.fleet.spacing_m
    k = first_world(cfg)
    ids = [u.id for u in k.units]
    k.reset()
    contacts, gaps = 0, []
    t = time.thread_time()
    while not k.done:
        rec = k.step()
        contacts += sum(1 for i in ids if rec.states[i].hull_collision_count > 0)
        if k.units[0].outcome is None and k.units[0].distance_m > m * spacing:
            p = [rec.states[i].position_m for i in ids]
            gaps += [math.dist(a[:2], b[:2]) / spacing for a, b in itertools.pairwise(p)]
    cpu = time.thread_time() - t
    k.close()
    lo, hi = (min(gaps), max(gaps)) if gaps else (math.nan, math.nan)
    inside = sum(1 for g in gaps if 0.8 <= g <= 1.2) / len(gaps) if gaps else math.nan
    print(
        f"convoy: {m} MuJoCo vehicles, lead drove {k.units[0].distance_m:.0f} m in {k.tick} "
        f"ticks ({cpu:.0f} s CPU), {k.outcome.value}; vehicle-tick hull contacts {contacts}; "
        f"straight-line gap / spacing {lo:.2f}..{hi:.2f}, {100 * inside:.1f} % within 0.8..1.2 "
        "(goal: 0 contacts, all within)"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="tiny sizes (a smoke run)")
    a = ap.parse_args()
    print(f"machine: 10^7 Python additions in {python_loop_s():.2f} s")
    if a.quick:
        mujoco_scaling(3, 5)
        real_time(2, 5)
        kinematic(20, 5)
        convoy(3, 40)
        return
    mujoco_scaling(50, 60)
    real_time(10, 100)
    kinematic(1000, 20)
    convoy(10, 8000, route_m=2000.0)


if __name__ == "__main__":
    main()
