"""Agreement of MuJoCo Warp batches with the CPU MuJoCo backend on paired Experiment-B runs.

Runs the shipped Experiment B (both conditions, paired seeds) once on the CPU MuJoCo backend
(one process, one episode at a time) and once as one MuJoCo Warp batch, then compares run by
run: outcome agreement, and the median relative difference of fuel on arrival (runs both
completed) and of ticks (runs with the same outcome).

    python benchmarks/batch_agreement.py --runs 100 --part cpu  --out out/agreement
    python benchmarks/batch_agreement.py --runs 100 --part warp --out out/agreement --device cpu
    python benchmarks/batch_agreement.py --out out/agreement --part compare

``--part all`` does the three in turn. Each part writes ``<part>.json`` (the per-run results).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np


def _tasks(runs: int, physics: str):
    from mjtestbed.experiments.b import b_tasks
    from mjtestbed.experiments.config import load_experiment_config, parse_experiment_config

    cfg = load_experiment_config("b", None)
    cfg = parse_experiment_config("b", {**cfg.model_dump(mode="json"), "runs": runs})
    return b_tasks(cfg, physics)


def run_part(part: str, runs: int, out: Path, device: str | None) -> None:
    t0 = time.perf_counter()
    cpu0 = time.process_time()
    if part == "cpu":
        from mjtestbed.experiments.episodes import supply_run
        from mjtestbed.experiments.runner import run_tasks

        tasks = _tasks(runs, "mujoco")
        results = run_tasks(supply_run, tasks, workers=1, progress=False)
    else:
        from mjtestbed.experiments.batch import run_tasks_warp
        from mjtestbed.physics.warp_device import select_device

        select_device(device)
        tasks = _tasks(runs, "warp")
        results = run_tasks_warp(tasks, progress=True, description="B on warp")
    wall = time.perf_counter() - t0
    rows = [
        {"key": t.key, "seed": t.seed, **{k: r[k] for k in ("outcome", "ticks",
                                                              "fuel_on_arrival_pct",
                                                              "distance_m", "backend")}}
        for t, r in zip(tasks, results, strict=True)
    ]  # fmt: skip
    out.mkdir(parents=True, exist_ok=True)
    load = os.getloadavg()
    doc = {
        "part": part,
        "runs_per_condition": runs,
        "episodes": len(rows),
        "wall_s": wall,
        "cpu_s": time.process_time() - cpu0,
        "loadavg": load,
        "device": device or "default",
        "rows": rows,
    }
    (out / f"{part}.json").write_text(json.dumps(doc, indent=1))
    print(f"{part}: {len(rows)} episodes in {wall:.0f} s wall (load {load[0]:.1f})")


def compare(out: Path) -> dict:
    cpu = {r["key"]: r for r in json.loads((out / "cpu.json").read_text())["rows"]}
    warp = {r["key"]: r for r in json.loads((out / "warp.json").read_text())["rows"]}
    keys = sorted(set(cpu) & set(warp))
    same = [k for k in keys if cpu[k]["outcome"] == warp[k]["outcome"]]
    both = [k for k in same if cpu[k]["outcome"] == "COMPLETED"]

    def rel(a, b):
        return abs(a - b) / max(abs(a), 1e-9)

    fuel = [rel(cpu[k]["fuel_on_arrival_pct"], warp[k]["fuel_on_arrival_pct"]) for k in both]
    ticks = [rel(cpu[k]["ticks"], warp[k]["ticks"]) for k in same]
    res = {
        "pairs": len(keys),
        "outcome_agreement": len(same) / len(keys) if keys else None,
        "median_fuel_on_arrival_rel_diff": float(np.median(fuel)) if fuel else None,
        "median_ticks_rel_diff": float(np.median(ticks)) if ticks else None,
        "p90_ticks_rel_diff": float(np.percentile(ticks, 90)) if ticks else None,
        "disagreements": [
            {
                "key": k,
                "cpu": cpu[k]["outcome"],
                "warp": warp[k]["outcome"],
                "cpu_ticks": cpu[k]["ticks"],
                "warp_ticks": warp[k]["ticks"],
            }
            for k in keys
            if k not in same
        ],
    }
    (out / "compare.json").write_text(json.dumps(res, indent=1))
    print(json.dumps({k: v for k, v in res.items() if k != "disagreements"}, indent=1))
    print(f"disagreements: {len(res['disagreements'])}")
    for d in res["disagreements"]:
        print(f"  {d}")
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=100, help="runs per condition (2 conditions)")
    ap.add_argument("--part", choices=("cpu", "warp", "compare", "all"), default="all")
    ap.add_argument("--out", type=Path, default=Path("out/batch_agreement"))
    ap.add_argument("--device", default=None, help="Warp device: cpu or cuda")
    a = ap.parse_args(argv)
    parts = ("cpu", "warp") if a.part == "all" else (a.part,) if a.part != "compare" else ()
    for p in parts:
        run_part(p, a.runs, a.out, a.device)
    if a.part in ("compare", "all"):
        compare(a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
