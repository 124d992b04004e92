"""Service shares of the default rendezvous scenario, with 95 % CIs, beside the paper's 60/20/20.

    python benchmarks/rendezvous.py --seeds 250     # >= 200 requests on the supply-run terrain
    python benchmarks/rendezvous.py --seeds 3       # a smoke run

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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=250)
    ap.add_argument("--physics", default="kinematic")
    a = ap.parse_args()
    print(f"machine: 10^7 Python additions in {python_loop_s():.2f} s")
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
