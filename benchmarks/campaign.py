"""Campaign benchmark: ground truth, falsification speed, rare-event coverage, STL cost.

Stages (all by default; pick with ``--stage``):

* ``grid``: a dense grid of real kinematic episodes over ``benchmarks/campaign_space.toml``
  (greedy resupply threshold x burn rate, one fixed seed): the failure region and its
  probability under the space's uniform distribution. Fine cells where the region lies
  (threshold 0-3 %), coarse cells above; the probability is the area of the violating cells.
* ``falsify``: evaluations to the first violation for random, the local search, optuna (TPE,
  CMA-ES) and cross-entropy over ``--reps`` repetitions. The objective is the grid's measured
  robustness (bilinear interpolation, so each method sees the real landscape without
  re-running episodes); then the same methods on three synthetic landscapes none of them was
  designed on (a corner of P = 1e-3 in 2-D, a ball of P = 0.01 in 4-D, a failure disc beside a
  passing decoy bowl in 2-D), where 1/P is exact.
* ``real``: the local search and TPE (``--real-reps`` each) and cross-entropy
  (``--real-ce-reps``) on real kinematic episodes of the benchmark space, to the first
  violation; random's expectation there is 1/P of the grid (its draws are independent).
* ``rare``: cross-entropy on a synthetic failure of probability 1.0e-3 (both cube coordinates
  in their top 3 % and 3.33 %): coverage of the 95 % CI over ``--ce-reps`` repetitions and the
  episodes Monte Carlo needs for the same relative error.
* ``stl``: the numpy fragment against rtamt on a 1500-tick two-signal formula.

Usage: ``python benchmarks/campaign.py [--stage grid|falsify|real|rare|stl] [--workers N]``;
results go to ``experiments/results/campaigns/benchmark/`` (``benchmark.json``, figures).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from mjtestbed.campaigns.campaign import Campaign, CampaignSettings
from mjtestbed.campaigns.evaluate import campaign_task
from mjtestbed.campaigns.methods import first_violation, make_method, search
from mjtestbed.campaigns.space import load_space
from mjtestbed.experiments.runner import run_tasks

HERE = Path(__file__).resolve().parent
SPACE = HERE / "campaign_space.toml"
OUT = HERE.parent / "experiments" / "results" / "campaigns" / "benchmark"
CACHE = HERE.parent / "out" / "benchmarks" / "campaign"
FINE_TOP_PCT, FINE_STEP, COARSE_STEP, BURN_CELLS = 3.0, 0.1, 2.0, 10
METHODS = (
    ("random", {}),
    ("local", {}),  # robustness-guided local search, its defaults (set before the first run)
    ("local", {"batch": 4}),  # 4 points a batch, for parallel workers
    ("optuna-tpe", {"batch": 1, "startup": 5}),
    ("optuna-tpe", {"batch": 1, "startup": 3}),  # fewer random trials before the model
    ("optuna-tpe", {"batch": 1, "startup": 5, "multivariate": False}),  # independent densities
    ("optuna-tpe", {}),  # the default batches of 8 trials
    ("optuna-cmaes", {"batch": 1}),
    ("optuna-cmaes", {"batch": 1, "sigma0": 0.3}),  # a wider first step than optuna's 1/6
    ("cross-entropy", {}),  # the default levels (budget / 10, at most 500)
    ("cross-entropy", {"level_size": 30}),
    ("cross-entropy", {"level_size": 20, "quantile": 0.2}),  # small levels, as a falsifier
)
REAL_METHODS = (
    ("local", {}),
    ("optuna-tpe", {"batch": 1, "startup": 5}),
    ("cross-entropy", {"level_size": 50}),
)


def label(method: str, options: dict) -> str:
    """``optuna-tpe batch=1 startup=5``."""
    return " ".join([method, *(f"{k}={v}" for k, v in options.items())])


P_RARE = 0.03 * (0.1 / 3.0)  # P(u0 > 0.97) * P(u1 > 1 - 1/30) = 1.0e-3


def grid_axes(space) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Cell centres and widths of the threshold axis (fine then coarse) and the burn axis."""
    th, br = space.parameters
    fine = np.arange(th.low, FINE_TOP_PCT, FINE_STEP)
    coarse = np.arange(FINE_TOP_PCT, th.high, COARSE_STEP)
    t_edges = np.concatenate([fine, coarse, [th.high]])
    b_edges = np.linspace(br.low, br.high, BURN_CELLS + 1)
    return (
        0.5 * (t_edges[1:] + t_edges[:-1]),
        np.diff(t_edges),
        0.5 * (b_edges[1:] + b_edges[:-1]),
        np.diff(b_edges),
    )


def stage_grid(workers: int | None) -> dict:
    """Run (or resume) the dense grid; returns the ground truth."""
    space, path = load_space(SPACE)
    camp = Campaign(space, path, CampaignSettings(method="random", budget=1), CACHE / "grid")
    tc, tw, bc, bw = grid_axes(space)
    th, br = space.parameters
    tasks = []
    for i, b in enumerate(bc):
        for j, t in enumerate(tc):
            u = np.array([(t - th.low) / (th.high - th.low), (b - br.low) / (br.high - br.low)])
            task, _ = camp.task(i * len(tc) + j, u)
            tasks.append(task)
    t0 = time.perf_counter()
    res = run_tasks(
        campaign_task,
        tasks,
        out_dir=CACHE / "grid",
        resume=True,
        workers=workers,
        description="grid",
    )
    wall = time.perf_counter() - t0
    rob = np.array([r["robustness"] for r in res]).reshape(len(bc), len(tc))
    area = np.outer(bw, tw) / ((th.high - th.low) * (br.high - br.low))
    p_true = float(np.sum(area * (rob < 0)))
    boundary = [float(tc[np.flatnonzero(row >= 0)[0]]) if (row >= 0).any() else None for row in rob]
    return {
        "episodes": len(tasks),
        "wall_s": round(wall, 1),
        "p_violation": p_true,
        "threshold_centres": tc.tolist(),
        "threshold_widths": tw.tolist(),
        "burn_centres": bc.tolist(),
        "robustness": rob.tolist(),
        "first_safe_threshold_pct": boundary,
    }


def surrogate(grid: dict):
    """Bilinear interpolation of the grid's robustness on the unit cube of the space."""
    from scipy.interpolate import RegularGridInterpolator

    space, _ = load_space(SPACE)
    th, br = space.parameters
    tc = (np.array(grid["threshold_centres"]) - th.low) / (th.high - th.low)
    bc = (np.array(grid["burn_centres"]) - br.low) / (br.high - br.low)
    f = RegularGridInterpolator(
        (bc, tc), np.array(grid["robustness"]), bounds_error=False, fill_value=None, method="linear"
    )

    def objective(u: np.ndarray, start: int) -> np.ndarray:
        return f(np.column_stack([u[:, 1], u[:, 0]]))

    # its own failure probability (what the falsifiers face), from a fine regular lattice
    g = (np.arange(2000) + 0.5) / 2000
    uu = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    return objective, float(np.mean(objective(uu, 0) < 0))


def first_hits(objective, method: str, options: dict, reps: int, cap: int) -> list[int | None]:
    """Evaluations to the first violation in each repetition (None: none within ``cap``)."""
    out = []
    for rep in range(reps):
        m = search(
            make_method(method, 2, cap, 1000 + rep, **options),
            objective,
            stop_at_first_violation=True,
        )
        out.append(first_violation(m.history.robustness))
    return out


def _stats(hits: list[int | None], cap: int) -> dict:
    x = np.array([h if h is not None else cap for h in hits], dtype=float)
    q25, q75 = np.percentile(x, [25, 75])
    return {
        "median": float(np.median(x)),
        "mean": float(x.mean()),
        "q25": float(q25),
        "q75": float(q75),
        "min": float(x.min()),
        "max": float(x.max()),
        "misses": sum(h is None for h in hits),
        "runs": hits,
    }


def _landscape_corner(rep: int):
    """2-D, P = 1.0e-3: both coordinates in their top 3 % and 3.33 % (the rare stage's)."""

    def f(u: np.ndarray, start: int) -> np.ndarray:
        return np.maximum(0.97 - u[:, 0], (1 - 1 / 30) - u[:, 1])

    return f, P_RARE


BALL_R4 = (0.02 / np.pi**2) ** 0.25  # a 4-ball of volume pi^2/2 r^4 = 0.01


def _landscape_ball(rep: int):
    """4-D, P = 0.01: a ball inside the cube, its centre drawn per repetition."""
    c = np.random.default_rng(10_000 + rep).uniform(0.25, 0.75, 4)

    def f(u: np.ndarray, start: int) -> np.ndarray:
        return np.linalg.norm(u - c, axis=1) - BALL_R4

    return f, 0.01


DISC_R = (0.01 / np.pi) ** 0.5  # a disc of area 0.01


def _landscape_decoy(rep: int):
    """2-D, P = 0.01: a failure disc beside a wide bowl whose bottom (robustness 0.2) passes.

    Robustness ``min(0.2 + |u - a|, 2 (|u - c| - r))``: most of the cube slopes toward the
    decoy ``a``; a local search must restart to find ``c``. Both are drawn per repetition,
    at least 0.4 apart.
    """
    rng = np.random.default_rng(20_000 + rep)
    while True:
        a, c = rng.uniform(0.1, 0.9, 2), rng.uniform(0.1, 0.9, 2)
        if np.linalg.norm(a - c) > 0.4:
            break

    def f(u: np.ndarray, start: int) -> np.ndarray:
        return np.minimum(
            0.2 + np.linalg.norm(u - a, axis=1), 2 * (np.linalg.norm(u - c, axis=1) - DISC_R)
        )

    return f, 0.01


LANDSCAPES = {
    "corner-2d (P=1e-3)": (2, _landscape_corner),
    "ball-4d (P=0.01)": (4, _landscape_ball),
    "decoy-2d (P=0.01)": (2, _landscape_decoy),
}


def stage_landscapes(reps: int) -> dict:
    """Every method on synthetic landscapes it was not designed on (known P, so 1/P exact).

    A repetition stops at 5/P evaluations (a miss, counted as 5/P: random misses with
    probability e^-5 = 0.7 %)."""
    out = {}
    for name, (dims, make) in LANDSCAPES.items():
        p = make(0)[1]
        cap = round(5 / p)
        res = {"p": p, "dims": dims, "random_expected": 1 / p, "cap": cap, "methods": {}}
        for m, opts in METHODS:
            t0 = time.perf_counter()
            hits = []
            for rep in range(reps):
                f, _ = make(rep)
                run = search(
                    make_method(m, dims, cap, 1000 + rep, **opts), f, stop_at_first_violation=True
                )
                hits.append(first_violation(run.history.robustness))
            st = _stats(hits, cap)
            st["ratio_expected_random_over_mean"] = res["random_expected"] / st["mean"]
            st["wall_s"] = round(time.perf_counter() - t0, 2)
            res["methods"][label(m, opts)] = st
            print(f"  [{name}] {label(m, opts)}: median {st['median']}", flush=True)
        out[name] = res
    return out


def stage_falsify(grid: dict, reps: int) -> dict:
    """Evaluations to first violation on the grid surrogate and on synthetic landscapes."""
    objective, p_sur = surrogate(grid)
    cap = 5000
    res = {"p_surrogate": p_sur, "random_expected": 1 / p_sur, "reps": reps, "cap": cap}
    res["methods"] = {}
    for m, opts in METHODS:
        t0 = time.perf_counter()
        name = label(m, opts)
        res["methods"][name] = _stats(first_hits(objective, m, opts, reps, cap), cap)
        res["methods"][name]["wall_s"] = round(time.perf_counter() - t0, 2)
        print(f"  [surrogate] {name}: median {res['methods'][name]['median']}", flush=True)
    # random's first hit is geometric: its expectation 1/P is the reference (30 runs are noisy)
    for s in res["methods"].values():
        s["ratio_expected_random_over_mean"] = res["random_expected"] / s["mean"]
    res["landscapes"] = stage_landscapes(reps)
    return res


def grid_check(grid: dict, cells: int, workers: int | None) -> dict:
    """Re-run ``cells`` grid cells (half of them the first safe cell of a row and the failing
    one before it, the rest drawn at random) and compare their robustness with the grid's: the
    ground truth still holds on this code only if they are equal."""
    space, path = load_space(SPACE)
    camp = Campaign(space, path, CampaignSettings(method="random", budget=1), CACHE / "check")
    tc, _, bc, _ = grid_axes(space)
    th, br = space.parameters
    rob = np.array(grid["robustness"])
    picks: list[tuple[int, int]] = []
    for i, row in enumerate(rob):
        j = int(np.argmax(row >= 0))
        if j > 0 and len(picks) < cells // 2:
            picks += [(i, j - 1), (i, j)]
    rng = np.random.default_rng(0)
    while len(picks) < cells:
        picks.append((int(rng.integers(len(bc))), int(rng.integers(len(tc)))))
    tasks = []
    for k, (i, j) in enumerate(picks):
        u = np.array([(tc[j] - th.low) / (th.high - th.low), (bc[i] - br.low) / (br.high - br.low)])
        tasks.append(camp.task(k, u)[0])
    res = run_tasks(
        campaign_task, tasks, out_dir=CACHE / "check", resume=True, workers=workers, progress=False
    )
    now = np.array([r["robustness"] for r in res])
    was = np.array([rob[i, j] for i, j in picks])
    return {
        "cells": len(picks),
        "identical": int(np.sum(now == was)),
        "same_sign": int(np.sum((now < 0) == (was < 0))),
        "max_abs_diff": float(np.max(np.abs(now - was))),
    }


def stage_real(reps: int, ce_reps: int, workers: int | None) -> dict:
    """Local search, TPE and cross-entropy on real kinematic episodes, to the first violation."""
    space, path = load_space(SPACE)
    out = {}
    for method, opts in REAL_METHODS:
        hits = []
        n = ce_reps if method == "cross-entropy" else reps
        t0 = time.perf_counter()
        tag = label(method, opts).replace(" ", "_")
        for rep in range(n):
            camp = Campaign(
                space,
                path,
                CampaignSettings(method=method, budget=400, seed=rep, method_options=opts),
                CACHE / f"real-{tag}-{rep}",
            )

            def evaluate(u: np.ndarray, start: int, camp=camp) -> np.ndarray:
                tasks = [camp.task(start + k, row)[0] for k, row in enumerate(u)]
                r = run_tasks(
                    campaign_task,
                    tasks,
                    out_dir=camp.out_dir,
                    resume=True,
                    workers=workers,
                    progress=False,
                )
                return np.array([x["robustness"] for x in r])

            m = search(camp.method, evaluate, stop_at_first_violation=True)
            hits.append(first_violation(m.history.robustness))
        if not hits:
            continue
        out[label(method, opts)] = {
            **_stats(hits, 400),
            "wall_s": round(time.perf_counter() - t0, 1),
        }
    return out


def stage_rare(reps: int, budget: int) -> dict:
    """Cross-entropy coverage of P = 1e-3 and its cost against Monte Carlo."""

    def objective(u: np.ndarray, start: int) -> np.ndarray:
        return np.maximum(0.97 - u[:, 0], (1 - 1 / 30) - u[:, 1])

    est, covered, rel = [], 0, []
    for rep in range(reps):
        m = search(make_method("cross-entropy", 2, budget, rep), objective)
        e = m.estimate()
        est.append(e.estimate)
        covered += e.ci_low <= P_RARE <= e.ci_high
        if e.relative_error is not None:
            rel.append(e.relative_error)
    est = np.array(est)
    emp_rel = float(est.std(ddof=1) / P_RARE)
    mc = (1 - P_RARE) / (P_RARE * emp_rel**2)
    return {
        "p_true": P_RARE,
        "reps": reps,
        "episodes_per_estimate": budget,
        "coverage": covered / reps,
        "mean_estimate_over_true": float(est.mean() / P_RARE),
        "relative_error_empirical": emp_rel,
        "relative_error_reported_median": float(np.median(rel)) if rel else None,
        "mc_episodes_same_relative_error": mc,
        "episode_ratio_mc_over_ce": mc / budget,
    }


def stage_stl(repeats: int = 20) -> dict:
    """numpy fragment vs rtamt (the reference) on the FACTS formula, 1500 ticks."""
    from mjtestbed.campaigns.stl import Formula

    rng = np.random.default_rng(0)
    sig = {
        "fuel_pct": 100 - np.cumsum(rng.random(1500) * 0.1),
        "dist_to_goal_m": np.linspace(200, 0, 1500) + rng.normal(0, 1, 1500),
    }
    text = "always (fuel_pct >= 5) and eventually[0:1500] (dist_to_goal_m <= 4)"
    f = Formula(text, sig)
    t0 = time.perf_counter()
    for _ in range(repeats):
        a = f.trace(sig)
    t_np = (time.perf_counter() - t0) / repeats
    t0 = time.perf_counter()
    for _ in range(3):
        b = f.rtamt_trace(sig)
    t_rt = (time.perf_counter() - t0) / 3
    return {
        "formula": text,
        "ticks": 1500,
        "numpy_ms": t_np * 1e3,
        "rtamt_ms": t_rt * 1e3,
        "ratio_rtamt_over_numpy": t_rt / t_np,
        "equal": bool(np.array_equal(a, b)),
    }


def figure(grid: dict, path: Path) -> None:
    """The ground-truth failure map."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6, 3.6), dpi=110, layout="constrained")
    ax = fig.subplots()
    tc, bc = np.array(grid["threshold_centres"]), np.array(grid["burn_centres"])
    rob = np.array(grid["robustness"])
    tt, bb = np.meshgrid(tc, bc)
    ax.scatter(tt[rob >= 0], bb[rob >= 0], s=4, c="tab:blue", label="satisfied")
    ax.scatter(tt[rob < 0], bb[rob < 0], s=6, c="tab:red", label="violated")
    ax.set_xscale("symlog", linthresh=3.0)
    ax.set_xlabel("greedy_request_pct, % (symlog: linear below 3 %)")
    ax.set_ylabel("logistics.r_base")
    ax.set_title(f"ground truth: P(violation) = {grid['p_violation']:.4f}")
    ax.legend(fontsize=8, loc="upper right")
    fig.savefig(path)


def _print_table(methods: dict) -> None:
    for m, s in methods.items():
        print(
            f"  {m:44s} median {s['median']:7.1f}  IQR [{s['q25']:6.1f}, {s['q75']:6.1f}]  "
            f"mean {s['mean']:7.1f}  misses {s['misses']}  (1/P)/mean "
            f"{s['ratio_expected_random_over_mean']:5.1f}x"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--stage", choices=("all", "grid", "falsify", "real", "rare", "stl"), default="all"
    )
    ap.add_argument("--reps", type=int, default=30, help="falsification repetitions")
    ap.add_argument("--real-reps", type=int, default=20, help="repetitions on real episodes")
    ap.add_argument(
        "--real-ce-reps", type=int, default=0, help="cross-entropy repetitions on real episodes"
    )
    ap.add_argument("--ce-reps", type=int, default=100, help="rare-event repetitions")
    ap.add_argument("--ce-budget", type=int, default=2000, help="episodes per CE estimate")
    ap.add_argument("--workers", type=int, default=None)
    args = ap.parse_args()
    OUT.mkdir(parents=True, exist_ok=True)
    path = OUT / "benchmark.json"
    res = json.loads(path.read_text()) if path.is_file() else {}
    if args.stage in ("all", "grid"):
        res["grid"] = stage_grid(args.workers)
        figure(res["grid"], OUT / "ground_truth.png")
        g = res["grid"]
        print(
            f"grid: {g['episodes']} kinematic episodes in {g['wall_s']} s; ground-truth "
            f"P(violation) = {g['p_violation']:.5f}"
        )
    if args.stage in ("all", "falsify"):
        res["falsify"] = stage_falsify(res["grid"], args.reps)
        f = res["falsify"]
        print(
            f"falsification on the grid surrogate (P = {f['p_surrogate']:.5f}), {f['reps']} "
            "repetitions: evaluations to first violation"
        )
        print(f"  random, expected (1/P): {f['random_expected']:.1f}")
        _print_table(f["methods"])
        for name, land in f["landscapes"].items():
            print(
                f"held-out landscape {name}, {land['dims']}-D, random expected {1 / land['p']:.0f}"
            )
            _print_table(land["methods"])
    if args.stage in ("all", "real"):
        res["grid_check"] = c = grid_check(res["grid"], 16, args.workers)
        print(
            f"grid check: {c['identical']} of {c['cells']} re-run cells identical, "
            f"{c['same_sign']} of the same sign, max |difference| {c['max_abs_diff']:.3g}"
        )
        res["real"] = stage_real(args.real_reps, args.real_ce_reps, args.workers)
        p_true = res["grid"]["p_violation"]
        print(f"real kinematic episodes (P = {p_true:.4f}, random expected {1 / p_true:.1f}):")
        for m, s in res["real"].items():
            print(
                f"  {m:44s} median {s['median']:6.1f}  mean {s['mean']:6.1f}  [{s['min']:.0f}, "
                f"{s['max']:.0f}]  (1/P)/mean {1 / p_true / s['mean']:5.1f}x  "
                f"{len(s['runs'])} reps, {s['wall_s']} s"
            )
    if args.stage in ("all", "rare"):
        res["rare"] = r = stage_rare(args.ce_reps, args.ce_budget)
        print(
            f"rare event P = {r['p_true']:.1e}: CE 95 % CI covers it in {r['coverage']:.0%} of "
            f"{r['reps']} repetitions; mean estimate / true = "
            f"{r['mean_estimate_over_true']:.3f}; relative error "
            f"{r['relative_error_empirical']:.3f} with {r['episodes_per_estimate']} episodes; "
            f"Monte Carlo needs {r['mc_episodes_same_relative_error']:.0f} "
            f"({r['episode_ratio_mc_over_ce']:.0f}x)"
        )
    if args.stage in ("all", "stl"):
        res["stl"] = s = stage_stl()
        print(
            f"STL ({s['ticks']} ticks): numpy {s['numpy_ms']:.3f} ms, rtamt (reference) "
            f"{s['rtamt_ms']:.1f} ms, ratio {s['ratio_rtamt_over_numpy']:.0f}x, equal "
            f"{s['equal']}"
        )
    path.write_text(json.dumps(res, indent=1) + "\n")


if __name__ == "__main__":
    main()
