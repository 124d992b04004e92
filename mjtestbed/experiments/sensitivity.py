"""Sensitivity sweeps (paper 6.4, Table 3): θ_max, key-terrain percentile, interdiction rate.

The terrain sweeps are analyses of the one experiment map. The interdiction sweep runs supply
runs for every planner in ``suts`` (the paper's baseline ``greedy`` and, beyond the paper,
``risk_aware``), so the table shows whether the testbed separates a robust planner from a
brittle one.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from mjtestbed.enums import TerrainClass
from mjtestbed.experiments.a import analysis_of, heightmap_of
from mjtestbed.experiments.batch import run_supply_tasks
from mjtestbed.experiments.config import SensitivityConfig
from mjtestbed.experiments.episodes import (
    EXTERNAL_SUT,
    base_episode_dict,
    condition_tasks,
    episode_dict,
    episode_rows,
    first_service_draws,
    stream_check,
    summarise_condition,
)
from mjtestbed.experiments.runner import Task, error_rows, task_seed
from mjtestbed.experiments.stats import judged, monotone, trend

PAPER_TABLE3 = {
    "interdiction_rate": [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6],
    "completion_rate": [1.00, 0.92, 0.90, 0.84, 0.80, 0.79, 0.76],
    "failures": [0, 8, 10, 16, 20, 21, 24],
    "mean_fuel_on_arrival": [55.4, 55.7, 55.1, 53.6, 50.7, 50.7, 45.4],
}
"""The paper's Table 3 (baseline heuristic planner, 100 runs a row)."""
PAPER_KEY_P95_FRACTION = 0.014
"""Paper 6.4: at the 95th percentile only 1.4% of the map is KEY_TERRAIN."""


def terrain_sweeps(cfg: SensitivityConfig) -> dict[str, Any]:
    """C_free, random-spawn failure and key-terrain share over the θ_max and P_k sweeps."""
    from mjtestbed.terrain.sampling import uniform_random

    hm = heightmap_of(cfg.terrain)
    rng = np.random.default_rng(task_seed(cfg.seed, 0))
    rnd = uniform_random(hm, cfg.spawn_probe_n, rng, analysis=analysis_of(cfg.terrain, 30.0, 80.0))
    rx, ry = np.asarray(rnd.x_m, np.float64), np.asarray(rnd.y_m, np.float64)
    no_go, key = np.uint8(TerrainClass.NO_GO), TerrainClass.KEY_TERRAIN
    slope_rows = []
    for theta in sorted(cfg.slope_max_deg):
        an = analysis_of(cfg.terrain, theta, 80.0)
        invalid = int(np.count_nonzero(an.class_at(rx, ry) == no_go))
        slope_rows.append(
            {
                "slope_max_deg": float(theta),
                "traversable_fraction": an.c_free,
                "random_invalid": invalid,
                "random_n": int(rx.size),
                "random_failure_rate": invalid / rx.size,
                "key_fraction": an.fraction(key),
            }
        )
    key_rows = []
    for pct in sorted(cfg.key_percentile):
        an = analysis_of(cfg.terrain, 30.0, pct)
        key_rows.append(
            {
                "key_percentile": float(pct),
                "key_threshold_m": an.key_threshold_m,
                "key_fraction": an.fraction(key),
                "corridor_fraction": an.fraction(TerrainClass.MOBILITY_CORRIDOR),
            }
        )
    return {"slope_sweep": slope_rows, "key_sweep": key_rows}


def sweep_suts(cfg: SensitivityConfig, sut_link: dict[str, Any] | None = None) -> tuple[str, ...]:
    """The planners of the interdiction sweep: the config's, or the one external SUT."""
    return cfg.suts if sut_link is None else (EXTERNAL_SUT,)


def sweep_tasks(
    cfg: SensitivityConfig, physics: str | None = None, sut_link: dict[str, Any] | None = None
) -> list[Task]:
    """Episode tasks of the interdiction sweep, planner by planner, rate by rate.

    With ``sut_link`` the external SUT replaces the config's planners (conditions
    ``external/pNN``).
    """
    base = base_episode_dict(cfg.episode)
    tasks: list[Task] = []
    branch = 0
    for sut in sweep_suts(cfg, sut_link):
        for p in cfg.interdiction_rate:
            ep = episode_dict(
                base,
                interdiction_rate=p,
                sut=base["sut"] if sut == EXTERNAL_SUT else sut,
                physics=physics or cfg.physics,
            )
            tasks += condition_tasks(
                f"{sut}/p{round(p * 100):02d}",
                ep,
                cfg.runs,
                cfg.seed,
                paired=cfg.paired,
                branch=branch,
                sut_link=sut_link,
            )
            branch += 1
    return tasks


def run_sensitivity(
    cfg: SensitivityConfig,
    *,
    physics: str | None = None,
    out_dir: Path | None = None,
    resume: bool = False,
    workers: int | None = None,
    backend: str = "local",
    ray_address: str | None = None,
    progress: bool = True,
    limit: int | None = None,
    sut_link: dict[str, Any] | None = None,
    retry_errors: bool = False,
) -> dict[str, Any]:
    """Run the sensitivity sweeps and return their results (the ``--json`` object).

    ``sut_link`` (a :class:`~mjtestbed.sut.remote.SutLink` dict) drives the interdiction sweep
    with an external SUT instead of the config's planners.
    """
    out: dict[str, Any] = {
        "experiment": "sensitivity",
        "seed": cfg.seed,
        "terrain": cfg.terrain.model_dump(mode="json"),
        "physics": physics or cfg.physics,
        "runs": cfg.runs,
        "paired": cfg.paired,
    }
    out.update(terrain_sweeps(cfg))
    tasks = sweep_tasks(cfg, physics, sut_link)
    results = run_supply_tasks(
        tasks,
        physics or cfg.physics,
        description="sensitivity: supply runs",
        out_dir=out_dir,
        resume=resume,
        workers=workers,
        backend=backend,
        ray_address=ray_address,
        progress=progress,
        limit=limit,
        retry_errors=retry_errors,
    )
    sweep: dict[str, list[dict[str, Any]]] = {}
    for sut in sweep_suts(cfg, sut_link):
        rows = []
        for p in sorted(cfg.interdiction_rate):
            name = f"{sut}/p{round(p * 100):02d}"
            res = [r for t, r in zip(tasks, results, strict=True) if t.params["condition"] == name]
            rows.append(summarise_condition(res, p))
        sweep[sut] = rows
    out["interdiction_sweep"] = sweep
    out["errors"] = error_rows(tasks, results)
    out["paper"] = {"table3": PAPER_TABLE3, "key_p95_fraction": PAPER_KEY_P95_FRACTION}
    out["episode_base"] = base_episode_dict(cfg.episode)
    out["checks"] = checks_sensitivity(out)
    if cfg.paired:
        out["service_stream"] = first_service_draws(
            [task_seed(cfg.seed, i) for i in range(cfg.runs)]
        )
        row = stream_check(out["service_stream"])
        if row is not None:
            out["checks"].append(row)
    out["_episodes"] = episode_rows(tasks, results)
    return out


def checks_sensitivity(res: dict[str, Any]) -> list[dict[str, Any]]:
    """Monotone-trend, planner-separation and service-share checks, stated plainly."""
    checks = []
    s = res["slope_sweep"]
    cfree = [r["traversable_fraction"] for r in s]
    checks.append(
        {
            "name": "C_free rises strictly with θ_max",
            "passed": monotone(cfree, increasing=True, strict=True),
            "detail": ", ".join(
                f"{r['slope_max_deg']:g}°: {r['traversable_fraction']:.3f}" for r in s
            ),
        }
    )
    fr = [r["random_failure_rate"] for r in s]
    checks.append(
        {
            "name": "random-spawn failure falls with θ_max",
            "passed": monotone(fr, increasing=False),
            "detail": ", ".join(
                f"{r['slope_max_deg']:g}°: {r['random_failure_rate']:.3f}" for r in s
            ),
        }
    )
    k = res["key_sweep"]
    kf = [r["key_fraction"] for r in k]
    checks.append(
        {
            "name": "KEY_TERRAIN share falls with the percentile (scarcity curve)",
            "passed": monotone(kf, increasing=False),
            "detail": ", ".join(f"P{r['key_percentile']:g}: {r['key_fraction']:.3f}" for r in k),
        }
    )
    for sut, rows in res["interdiction_sweep"].items():
        ps = [r["interdiction_rate"] for r in rows]
        cr = [r["completion_rate"] for r in rows]
        tr = trend(ps, cr)
        checks.append(
            {
                "name": f"{sut}: completion never rises with interdiction (monotone)",
                "passed": monotone(cr, increasing=False),
                "detail": ", ".join(f"{p:.0%}: {c:.0%}" for p, c in zip(ps, cr, strict=True))
                + f"; Kendall τ={tr['kendall_tau']:.2f}"
                + (f"; reversals {tr['reversals']}" if tr["reversals"] else ""),
            }
        )
        for key, what in (
            ("first_service_check", "first request of each run"),
            ("service_check", "all requests pooled (descriptive: optional stopping biases it)"),
        ):
            bad = [f"p={r['interdiction_rate']:g}" for r in rows if not r[key]["all_inside"]]
            n_req = sum(r[key]["requests"] for r in rows)
            check = {
                "name": f"{sut}: service outcome shares inside binomial 95% CI of "
                f"(1-p, p/2, p/2) at every rate; {what}",
                "passed": not bad,
                "detail": f"{n_req} requests in all; outside at {', '.join(bad)}"
                if bad
                else f"{n_req} requests in all",
            }
            checks.append(judged(check, min(r[key]["requests"] for r in rows)))
    suts = list(res["interdiction_sweep"])
    if "greedy" in suts and "risk_aware" in suts:
        g = res["interdiction_sweep"]["greedy"]
        r = res["interdiction_sweep"]["risk_aware"]
        contested = [i for i, row in enumerate(g) if row["interdiction_rate"] > 0]
        wins = sum(1 for i in contested if r[i]["completion_rate"] >= g[i]["completion_rate"])
        checks.append(
            {
                "name": "risk_aware completes at least as often as greedy at every p > 0",
                "passed": wins == len(contested),
                "detail": ", ".join(
                    f"{g[i]['interdiction_rate']:.0%}: {g[i]['completion_rate']:.0%} vs "
                    f"{r[i]['completion_rate']:.0%}"
                    for i in contested
                ),
            }
        )
    return checks
