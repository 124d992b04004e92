"""The storm study: does a SUT that replans when weather reclassifies the map survive a storm
more often than the paper's greedy, which plans once?

Each run is one seed of a storm scenario (default ``experiments/storm_clay.toml``) driven by each
SUT, paired: run ``i`` of every SUT has the same seed, so the same map, soil, start, goal and
storm. Per SUT it reports the survival rate (the share of runs ``COMPLETED``) with its Wilson
95 % interval and the outcomes; per run, the share of the corridor (the cells that were
``MOBILITY_CORRIDOR`` at tick 0) that the storm turned ``NO_GO``; and the paired difference in
survival of each SUT against the first, with its Student-t interval.

    python -m mjtestbed.experiments.storm --runs 100 --workers 2 [--config FILE] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mjtestbed.enums import TerrainClass
from mjtestbed.errors import ConfigError
from mjtestbed.experiments.runner import Task, is_error, run_tasks, task_seed
from mjtestbed.experiments.stats import mean_ci, paired_difference, wilson
from mjtestbed.paths import data_dir

SUTS = ("greedy", "replanning")
"""The SUTs compared by default: the paper's greedy (plans once) against greedy that replans."""
DEFAULT_SEED = 2026


def storm_run(params: dict[str, Any], seed: int) -> dict[str, Any]:
    """Task: one storm episode of ``params["episode"]`` (a config dict) with ``params["sut"]``;
    its outcome and the corridor cells the storm turned NO_GO."""
    from mjtestbed.kernel import EnvironmentLogicKernel
    from mjtestbed.kernel.config import parse_config

    cfg = parse_config(params["episode"], source="storm task").override({"sut": params["sut"]})
    k = EnvironmentLogicKernel(cfg, seed)
    k.reset()
    corridor = k.scenario.analysis.classes == TerrainClass.MOBILITY_CORRIDOR
    while not k.done:
        k.step()
    drowned = corridor & (k.scenario.analysis.classes == TerrainClass.NO_GO)
    out = {
        "sut": params["sut"],
        "run": params["run"],
        "outcome": k.outcome.value if k.outcome is not None else "TIMEOUT",
        "reason": k.outcome_reason,
        "ticks": k.tick,
        "corridor_cells": int(corridor.sum()),
        "corridor_drowned": int(drowned.sum()),
        "terrain_revision": k.manifest.environment.terrain_revision or 0,
    }
    k.close()
    return out


def storm_tasks(episode: dict[str, Any], suts: Sequence[str], runs: int, seed: int) -> list[Task]:
    """Run ``i`` of every SUT on the seed ``task_seed(seed, i)`` (paired)."""
    return [
        Task(f"{sut}/{i:04d}", {"episode": episode, "sut": sut, "run": i}, task_seed(seed, i))
        for sut in suts
        for i in range(runs)
    ]


def summarise_storm(rows: Sequence[dict[str, Any]], suts: Sequence[str]) -> dict[str, Any]:
    """Survival per SUT (Wilson interval), outcomes, the drowned corridor share and the paired
    survival differences against the first SUT; ERROR rows are counted, not judged."""
    ok = [r for r in rows if not is_error(r)]
    by_sut: dict[str, Any] = {}
    survived: dict[str, dict[int, float]] = {}
    for sut in suts:
        mine = [r for r in ok if r["sut"] == sut]
        done = sum(r["outcome"] == "COMPLETED" for r in mine)
        lo, hi = wilson(done, len(mine))
        survived[sut] = {r["run"]: float(r["outcome"] == "COMPLETED") for r in mine}
        by_sut[sut] = {
            "runs": len(mine),
            "survived": done,
            "survival": done / len(mine) if mine else None,
            "ci_low": lo,
            "ci_high": hi,
            "outcomes": dict(sorted(Counter(r["outcome"] for r in mine).items())),
        }
    first = suts[0]
    drowned = [r["corridor_drowned"] / r["corridor_cells"] for r in ok if r["corridor_cells"]]
    return {
        "runs": max((v["runs"] for v in by_sut.values()), default=0),
        "errors": len(rows) - len(ok),
        "suts": by_sut,
        "corridor_drowned": mean_ci(drowned, bounds=(0.0, 1.0)),
        "differences": {sut: paired_difference(survived[first], survived[sut]) for sut in suts[1:]},
    }


def _span(ci: dict[str, Any], sign: str) -> str:
    """`` [lo, hi]`` of a :func:`mean_ci` in percent ('' without an interval)."""
    if ci["ci_low"] is None:
        return ""
    return f" [{100 * ci['ci_low']:{sign}.1f}, {100 * ci['ci_high']:{sign}.1f}]"


def table(summary: dict[str, Any]) -> str:
    """The summary as a Markdown table, the drowned corridor and the paired differences."""
    lines = ["| SUT | runs | survived | survival [95 % Wilson] | outcomes |", "|---" * 5 + "|"]
    for sut, v in summary["suts"].items():
        rate = "—" if v["survival"] is None else f"{100 * v['survival']:.1f} %{_span(v, '')}"
        outcomes = ", ".join(f"{k} {n}" for k, n in v["outcomes"].items())
        lines.append(f"| {sut} | {v['runs']} | {v['survived']} | {rate} | {outcomes} |")
    c = summary["corridor_drowned"]
    if c["mean"] is not None:
        share = f"{100 * c['mean']:.1f} %{_span(c, '')}"
        lines.append(f"\ncorridor cells the storm turned NO_GO: {share} (mean over runs)")
    first = next(iter(summary["suts"]))
    for sut, d in summary["differences"].items():
        if d["mean"] is not None:
            lines.append(f"{sut} − {first}: {100 * d['mean']:+.1f} pp{_span(d, '+')} (paired)")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """``python -m mjtestbed.experiments.storm``: run the study, print the table (or JSON)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", type=Path, default=data_dir("experiments") / "storm_clay.toml")
    ap.add_argument("--runs", type=int, default=100, help="seeds per SUT (paired)")
    ap.add_argument("--seed", type=int, default=DEFAULT_SEED, help="root seed")
    ap.add_argument(
        "--suts", default=",".join(SUTS), help="comma-separated, the first the reference"
    )
    ap.add_argument("--workers", type=int, default=None, help="worker processes (default: CPUs)")
    ap.add_argument("--out", type=Path, default=None, help="keep the runs here (--resume them)")
    ap.add_argument("--resume", action="store_true", help="finish the runs kept in --out")
    ap.add_argument("--json", action="store_true", help="print the summary as JSON")
    a = ap.parse_args(argv)
    from mjtestbed.kernel.config import load_config
    from mjtestbed.sut.planners import SUTS as BUILTIN

    try:
        suts = [s.strip() for s in a.suts.split(",") if s.strip()]
        unknown = [s for s in suts if s not in BUILTIN]
        if len(suts) < 2 or unknown:
            raise ConfigError(
                f"--suts={a.suts!r}: give two or more of {', '.join(BUILTIN)}"
                + (f" (unknown: {', '.join(unknown)})" if unknown else "")
            )
        if a.runs < 1 or a.seed < 0:
            raise ConfigError(f"--runs={a.runs} must be >= 1 and --seed={a.seed} >= 0")
        cfg = load_config(a.config)
        if cfg.weather is None:
            raise ConfigError(f"--config {a.config}: no [weather] section, so no storm")
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    tasks = storm_tasks(cfg.model_dump(mode="json"), suts, a.runs, a.seed)
    rows = run_tasks(
        storm_run, tasks, out_dir=a.out, resume=a.resume, workers=a.workers, progress=not a.json
    )
    summary = summarise_storm([r for r in rows if r is not None], suts)
    summary["config"] = str(a.config)
    if a.json:
        print(json.dumps(summary, indent=2))
    else:
        print(table(summary), end="")
    return 3 if summary["errors"] else 0


if __name__ == "__main__":
    sys.exit(main())
