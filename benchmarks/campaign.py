"""Campaign benchmark: ground truth, falsification speed, rare-event coverage, STL cost.

Stages (all by default; pick with ``--stage``):

* ``grid``: a dense grid of real kinematic episodes over ``benchmarks/campaign_space.toml``
  (greedy resupply threshold x burn rate, one fixed seed): the failure region and its
  probability under the space's uniform distribution. Fine cells where the region lies
  (threshold 0-3 %), coarse cells above; the probability is the area of the violating cells.
* ``falsify``: evaluations to the first violation for random, optuna (TPE, CMA-ES) and
  cross-entropy over ``--reps`` repetitions. The objective is the grid's measured robustness
  (bilinear interpolation, so each method sees the real landscape without re-running
  episodes), then a few repetitions on real episodes confirm it.
* ``rare``: cross-entropy on a synthetic failure of probability 1.0e-3 (both cube coordinates
  in their top 3 % and 3.33 %): coverage of the 95 % CI over ``--ce-reps`` repetitions and the
  episodes Monte Carlo needs for the same relative error.
* ``stl``: the numpy fragment against rtamt on a 1500-tick two-signal formula.

Usage: ``python benchmarks/campaign.py [--stage grid|falsify|rare|stl] [--workers N]``;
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
    ("optuna-tpe", {"batch": 1, "startup": 5}),
    ("optuna-tpe", {"batch": 1, "startup": 3}),  # fewer random trials before the model
    ("optuna-tpe", {}),  # the default batches of 8 trials
    ("optuna-cmaes", {"batch": 1}),
    ("cross-entropy", {}),  # the default levels (budget / 10, at most 500)
    ("cross-entropy", {"level_size": 30}),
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
    return {
        "median": float(np.median(x)),
        "mean": float(x.mean()),
        "misses": sum(h is None for h in hits),
        "runs": hits,
    }


def stage_falsify(grid: dict, reps: int, real_reps: int, workers: int | None) -> dict:
    """Evaluations to first violation on the grid surrogate, and a real-episode check."""
    objective, p_sur = surrogate(grid)
    cap = 5000
    res = {"p_surrogate": p_sur, "random_expected": 1 / p_sur, "reps": reps, "cap": cap}
    res["methods"] = {}
    for m, opts in METHODS:
        t0 = time.perf_counter()
        name = label(m, opts)
        res["methods"][name] = _stats(first_hits(objective, m, opts, reps, cap), cap)
        res["methods"][name]["wall_s"] = round(time.perf_counter() - t0, 2)
    # random's first hit is geometric: its expectation 1/P is the reference (30 runs are noisy)
    for s in res["methods"].values():
        s["ratio_expected_random_over_mean"] = res["random_expected"] / s["mean"]
    res["real"] = stage_real(real_reps, workers)
    return res


def stage_real(reps: int, workers: int | None) -> dict:
    """Optuna TPE and cross-entropy on real kinematic episodes, stopping at the first violation."""
    space, path = load_space(SPACE)
    out = {}
    for method, opts in (
        ("optuna-tpe", {"batch": 1, "startup": 5}),
        ("cross-entropy", {"level_size": 50}),
    ):
        hits = []
        t0 = time.perf_counter()
        tag = label(method, opts).replace(" ", "_")
        for rep in range(reps):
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stage", choices=("all", "grid", "falsify", "rare", "stl"), default="all")
    ap.add_argument("--reps", type=int, default=30, help="falsification repetitions")
    ap.add_argument("--real-reps", type=int, default=3, help="repetitions on real episodes")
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
        res["falsify"] = stage_falsify(res["grid"], args.reps, args.real_reps, args.workers)
        f = res["falsify"]
        print(
            f"falsification on the grid surrogate (P = {f['p_surrogate']:.5f}), {f['reps']} "
            "repetitions: evaluations to first violation"
        )
        print(f"  random, expected (1/P): {f['random_expected']:.1f}")
        for m, s in f["methods"].items():
            print(
                f"  {m:34s} median {s['median']:7.1f}  mean {s['mean']:7.1f}  misses "
                f"{s['misses']}  ratio (1/P) / mean {s['ratio_expected_random_over_mean']:5.1f}x"
            )
        for m, s in f["real"].items():
            print(f"  real episodes {m:34s} runs {s['runs']} ({s['wall_s']} s)")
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
