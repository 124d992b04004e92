"""Experiment B (paper 6.3, 7.2): logistics stress, permissive vs contested supply runs."""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any

from mjtestbed.experiments.batch import run_supply_tasks
from mjtestbed.experiments.config import ExperimentBConfig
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
from mjtestbed.experiments.runner import Task, error_rows
from mjtestbed.experiments.stats import judged

PAPER_B = {
    "permissive": {
        "completion_rate": 1.00,
        "starvations": 0,
        "mttf_ticks": None,
        "mean_fuel_on_arrival": 55.4,
        "service": {"success": 1.0, "denial": 0.0, "latency": 0.0},
    },
    "contested": {
        "completion_rate": 0.82,
        "starvations": 18,
        "mttf_ticks": 104.4,
        "mean_fuel_on_arrival": 53.2,
        "service": {"success": 0.62, "denial": 0.20, "latency": 0.18},
    },
}
"""The paper's Table 2, section 7.2 and Figure 4 (service shares are read off Figure 4)."""


def b_tasks(
    cfg: ExperimentBConfig, physics: str | None = None, sut_link: dict[str, Any] | None = None
) -> list[Task]:
    """Every episode task of Experiment B, condition by condition (``sut_link``: an external
    SUT drives every run)."""
    base = base_episode_dict(cfg.episode)
    tasks: list[Task] = []
    for j, cond in enumerate(cfg.conditions):
        ep = episode_dict(
            base,
            interdiction_rate=cond.interdiction_rate,
            sut=cfg.sut,
            physics=physics or cfg.physics,
        )
        tasks += condition_tasks(
            cond.name, ep, cfg.runs, cfg.seed, paired=cfg.paired, branch=j, sut_link=sut_link
        )
    return tasks


def run_b(
    cfg: ExperimentBConfig,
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
    """Run Experiment B and return its results (the ``--json`` object).

    Args:
        cfg: the experiment config.
        physics: override of ``cfg.physics`` (``mujoco``, ``kinematic`` or ``warp``: one
            MuJoCo Warp batch, :mod:`mjtestbed.experiments.batch`).
        out_dir, resume, workers, backend, ray_address, progress, limit, retry_errors: see
            :func:`mjtestbed.experiments.runner.run_tasks`.
        sut_link: an external SUT (a :class:`~mjtestbed.sut.remote.SutLink` dict) instead of
            ``cfg.sut``.
    """
    tasks = b_tasks(cfg, physics, sut_link)
    results = run_supply_tasks(
        tasks,
        physics or cfg.physics,
        description="B: supply runs",
        out_dir=out_dir,
        resume=resume,
        workers=workers,
        backend=backend,
        ray_address=ray_address,
        progress=progress,
        limit=limit,
        retry_errors=retry_errors,
    )
    out: dict[str, Any] = {
        "experiment": "b",
        "seed": cfg.seed,
        "sut": cfg.sut if sut_link is None else EXTERNAL_SUT,
        "physics": physics or cfg.physics,
        "runs": cfg.runs,
        "paired": cfg.paired,
    }
    for cond in cfg.conditions:
        res = [r for t, r in zip(tasks, results, strict=True) if t.params["condition"] == cond.name]
        out[cond.name] = summarise_condition(res, cond.interdiction_rate)
    out["errors"] = error_rows(tasks, results)
    out["episode_base"] = base_episode_dict(cfg.episode)
    t = out["episode_base"]["terrain"]
    if t.get("file"):  # an AO from a DEM: its name, bbox and CRS go with the results
        from mjtestbed.terrain.ao import area_manifest

        out["ao"] = area_manifest(
            t["file"],
            bbox=t.get("bbox"),
            bbox_crs=t.get("bbox_crs", "lonlat"),
            window=t.get("window"),
            resample_m=t.get("resample_m"),
        )
    out["paper"] = PAPER_B
    out["checks"] = checks_b(cfg, out)
    if cfg.paired:
        out["service_stream"] = first_service_draws(
            [t.seed for t in tasks if t.params["condition"] == cfg.conditions[0].name]
        )
        row = stream_check(out["service_stream"])
        if row is not None:
            out["checks"].append(row)
    out["_episodes"] = episode_rows(tasks, results)
    return out


def checks_b(cfg: ExperimentBConfig, res: dict[str, Any]) -> list[dict[str, Any]]:
    """Shape checks: completion falls with interdiction; service shares match eq. 6."""
    checks = []
    conds = sorted(cfg.conditions, key=lambda c: c.interdiction_rate)
    rates = [res[c.name]["completion_rate"] for c in conds]
    checks.append(
        {
            "name": "completion does not rise with interdiction",
            "passed": all(a >= b for a, b in itertools.pairwise(rates)),
            "detail": ", ".join(
                f"{c.name} (p={c.interdiction_rate:g}): {r:.0%}"
                for c, r in zip(conds, rates, strict=True)
            ),
        }
    )
    if len(conds) >= 2:
        lo, hi = res[conds[0].name], res[conds[-1].name]
        checks.append(
            {
                "name": "interdiction induces failures (contested completion < permissive)",
                "passed": hi["completion_rate"] < lo["completion_rate"],
                "detail": f"{lo['completion_rate']:.0%} vs {hi['completion_rate']:.0%}",
            }
        )
    for c in conds:
        for key, what in (
            ("first_service_check", "first request of each run"),
            ("service_check", "all requests pooled (descriptive: optional stopping biases it)"),
        ):
            sc = res[c.name][key]
            check = {
                "name": f"{c.name}: service outcome shares inside binomial 95% CI of "
                f"(1-p, p/2, p/2), p={c.interdiction_rate:g}; {what}",
                "passed": sc["all_inside"],
                "detail": share_detail(sc),
            }
            checks.append(judged(check, sc["requests"]))
    return checks


def share_detail(sc: dict[str, Any]) -> str:
    """``n requests: success 0.62 [0.52, 0.71] vs 0.60; ...`` for a service share check."""
    parts = [
        f"{k} {sc[k]['observed']:.3f} [{sc[k]['ci_low']:.3f}, {sc[k]['ci_high']:.3f}] "
        f"vs {sc[k]['expected']:.3f}"
        for k in ("success", "denial", "latency")
    ]
    return f"{sc['requests']} requests: " + "; ".join(parts)
