"""Service shares of the default rendezvous scenario, with 95 % CIs, beside the paper's 60/20/20.

    python benchmarks/rendezvous.py --seeds 250     # >= 200 requests on the supply-run terrain
    python benchmarks/rendezvous.py --seeds 3       # a smoke run
    python benchmarks/rendezvous.py --seeds 0 --real-time 600   # the 20-vehicle MuJoCo episode

With ``--real-time TICKS`` it also runs a rendezvous episode of 12 manoeuvre units and 6
tankers from 2 depots on MuJoCo (one process, one core) for TICKS ticks and prints its
simulated seconds per CPU second (goal of issue 28: >= 1x real time), beside a one-vehicle
MuJoCo run of the same terrain in the same process (the plain reference).

Runs ``experiments/rendezvous_default.toml`` (kinematic) for seeds 0..N-1 and counts how the
SUT's unit's requests ended (SUCCESS: the transfer began within ``on_time_s``; LATENCY: later;
DENIAL: no tanker free, or it was lost), the units' fates, and the largest fuel-ledger residual.
"""

from __future__ import annotations

import argparse
import collections
import math
import time
from pathlib import Path

from fleet import cpu_per_tick
from machine import python_loop_s

from mjtestbed.kernel import run_episode
from mjtestbed.kernel.config import load_config

SCENARIO = Path(__file__).resolve().parents[1] / "experiments" / "rendezvous_default.toml"
PAPER = {"success": 0.60, "latency": 0.20, "denial": 0.20}


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of a binomial share."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def rendezvous_fleet(units: int, tankers: int, depots: int, backend: str):
    """The default scenario with ``units`` manoeuvre units (sampled starts and goals) and
    ``tankers`` tankers spread over ``depots`` sampled depots; the mission: all arrive."""
    base = load_config(SCENARIO)
    fleet = [{"id": "alpha"}] + [
        {"id": f"unit-{i:02d}", "spawn": "sampled", "goal": "sampled"} for i in range(1, units)
    ]
    fleet += [
        {"id": f"tanker-{i:02d}", "role": "tanker", "home": f"depot-{i % depots}",
         "platform": "wheeled_diesel", "cargo_pct": 300.0}
        for i in range(tankers)
    ]  # fmt: skip
    stock = [{"id": f"depot-{j}", "xy": "sampled", "stock_pct": 1000.0} for j in range(depots)]
    return base.override(
        {"backend": backend, "fleet.units": fleet, "fleet.mission": "all",
         "resupply.depots": stock, "mission.max_ticks": 10**6}
    )  # fmt: skip


def real_time(ticks: int) -> None:
    """Simulated seconds per CPU second of the 20-vehicle rendezvous episode on MuJoCo."""
    one = load_config(SCENARIO).override({"backend": "mujoco", "fleet.units": [{"id": "alpha"}],
                                          "resupply.model": "bernoulli"})  # fmt: skip
    per_one = cpu_per_tick(one, ticks)
    cfg = rendezvous_fleet(12, 6, 2, "mujoco")
    per = cpu_per_tick(cfg, ticks)
    print(
        f"real time: 12 units + 6 tankers (2 depots) on MuJoCo, {1e3 * per:.1f} ms CPU per "
        f"{1e3 * cfg.dt_s:.0f} ms tick: x{cfg.dt_s / per:.2f} real time (goal >= 1); one "
        f"vehicle: {1e3 * per_one:.1f} ms (x{cfg.dt_s / per_one:.1f}); 18 vehicles cost "
        f"{per / per_one:.1f}x one"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=250)
    ap.add_argument("--physics", default="kinematic")
    ap.add_argument(
        "--real-time",
        type=int,
        default=0,
        metavar="TICKS",
        help="also time the 20-vehicle MuJoCo rendezvous episode for TICKS ticks",
    )
    a = ap.parse_args()
    print(f"machine: 10^7 Python additions in {python_loop_s():.2f} s")
    if a.real_time:
        real_time(a.real_time)
    if not a.seeds:
        return
    cfg = load_config(SCENARIO).override({"backend": a.physics})
    svc: collections.Counter[str] = collections.Counter()
    fates: collections.Counter[str] = collections.Counter()
    residual = 0.0
    t = time.perf_counter()
    for seed in range(a.seeds):
        s = run_episode(cfg, seed)
        unit, tanker = s.vehicles[0], s.vehicles[1]
        svc.update(unit.service.model_dump())
        fates[f"{unit.id} {unit.outcome.value}"] += 1
        fates[f"{tanker.id} {tanker.outcome.value}"] += 1
        residual = max(residual, abs(s.fuel_balance["residual_pct"]))
    n = sum(svc.values())
    print(f"{a.seeds} episodes ({a.physics}, {time.perf_counter() - t:.0f} s), {n} requests")
    for name in ("success", "latency", "denial"):
        lo, hi = wilson(svc[name], n)
        print(
            f"  {name:8s} {svc[name]:4d}  {svc[name] / max(n, 1):6.1%}  95 % CI "
            f"[{lo:.1%}, {hi:.1%}]  paper {PAPER[name]:.0%}"
        )
    print("  fates: " + ", ".join(f"{k} {v}" for k, v in sorted(fates.items())))
    print(f"  largest fuel-ledger residual {residual:.1e} % of a tank")


if __name__ == "__main__":
    main()
