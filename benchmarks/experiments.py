"""Benchmark: wall time of Experiment B (200 supply runs) on both physics backends, and scaling.

Prints, for each physics backend, the wall time of Experiment B (``--runs`` per condition,
permissive and contested) through the runner with 1 and 2 workers, episodes per second per
core, and the 1 -> 2 worker speed-up. The reference is a plain serial loop over the same
episode tasks in this process (no runner, no store, no pool): the runner's overhead is the
ratio of its 1-worker time to that loop.

    .venv/bin/python benchmarks/experiments.py                 # full: 200 runs a backend
    .venv/bin/python benchmarks/experiments.py --runs 20 --mujoco-runs 5   # quick look
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time

os.environ.setdefault("MUJOCO_GL", "disable")

from mjtestbed.experiments.b import b_tasks, run_b
from mjtestbed.experiments.config import parse_experiment_config
from mjtestbed.experiments.episodes import supply_run
from mjtestbed.experiments.runner import default_workers


def _timed_run(cfg, workers: int) -> tuple[float, dict]:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        res = run_b(cfg, workers=workers, out_dir=tmp, progress=False)
        return time.perf_counter() - t0, res


def bench(physics: str, runs: int, scaling_runs: int, seed: int, repeats: int = 2) -> dict:
    """Time one backend: plain loop (reference), runner 1 worker, runner 2 workers."""
    cfg = parse_experiment_config("b", {"runs": runs, "physics": physics, "seed": seed})
    small = parse_experiment_config("b", {"runs": scaling_runs, "physics": physics, "seed": seed})
    n = 2 * runs
    n_small = 2 * scaling_runs
    out: dict = {"physics": physics, "episodes": n}
    # Warm up imports and caches (the pool's workers pay this themselves, as users do).
    supply_run(b_tasks(small)[0].params, b_tasks(small)[0].seed)

    tasks = b_tasks(small)
    out["scaling_episodes"] = n_small
    # The machine is shared: interleave the three and keep each one's best of `repeats`.
    plain_s, w1s, w2s = [], [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        plain = [supply_run(t.params, t.seed) for t in tasks]
        plain_s.append(time.perf_counter() - t0)
        w1, res1 = _timed_run(small, 1)
        w1s.append(w1)
        w2, res2 = _timed_run(small, 2)
        w2s.append(w2)
    out["plain_loop_s"] = min(plain_s)
    w1, w2 = min(w1s), min(w2s)
    out["repeats"] = repeats
    assert res1["_episodes"] == res2["_episodes"], "results differ between 1 and 2 workers"
    assert [r["outcome"] for r in plain] == [e["outcome"] for e in res1["_episodes"]]
    out["runner_1_worker_s"] = w1
    out["runner_2_workers_s"] = w2
    out["speedup_1_to_2"] = w1 / w2
    out["runner_overhead_vs_plain"] = w1 / out["plain_loop_s"]
    if runs == scaling_runs:
        full_s, res = w2, res2
    else:
        full_s, res = _timed_run(cfg, 2)
    out["experiment_b_2_workers_s"] = full_s
    out["episodes_per_s"] = n / full_s
    out["episodes_per_s_per_core"] = n / full_s / 2
    out["completion"] = {
        c: res[c]["completion_rate"] for c in ("permissive", "contested") if c in res
    }
    return out


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print its figures (and one JSON line)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=100, help="kinematic runs per condition")
    ap.add_argument("--mujoco-runs", type=int, default=100, help="mujoco runs per condition")
    ap.add_argument(
        "--mujoco-scaling-runs",
        type=int,
        default=15,
        help="mujoco runs per condition for the 1 vs 2 worker comparison",
    )
    ap.add_argument("--seed", type=int, default=2026)
    args = ap.parse_args(argv)
    print(
        f"cores available: {default_workers()}; load average {os.getloadavg()[0]:.1f} "
        "(shared machine: timings are noisy; each scaling figure is the best of 2)"
    )
    rows = [
        bench("kinematic", args.runs, args.runs, args.seed),
        bench(
            "mujoco", args.mujoco_runs, min(args.mujoco_scaling_runs, args.mujoco_runs), args.seed
        ),
    ]
    for r in rows:
        print(
            f"\n{r['physics']}: Experiment B, {r['episodes']} runs, 2 workers: "
            f"{r['experiment_b_2_workers_s']:.1f} s = {r['episodes_per_s']:.2f} episodes/s = "
            f"{r['episodes_per_s_per_core']:.2f} episodes/s/core"
        )
        print(
            f"  scaling on {r['scaling_episodes']} runs: plain loop {r['plain_loop_s']:.1f} s, "
            f"runner 1 worker {r['runner_1_worker_s']:.1f} s "
            f"(x{r['runner_overhead_vs_plain']:.2f} of the plain loop), 2 workers "
            f"{r['runner_2_workers_s']:.1f} s: speed-up 1->2 = {r['speedup_1_to_2']:.2f}x"
        )
        print(f"  completion: {r['completion']}")
    print(f"\nload average at the end: {os.getloadavg()[0]:.1f}")
    print(json.dumps(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
