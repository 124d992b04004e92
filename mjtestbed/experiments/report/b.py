"""Experiment B's report: the endurance and service tables beside the paper's Table 2,
Figures 3 and 4."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from mjtestbed.experiments.report.common import (
    SERVICE_OUTCOMES,
    checks_md,
    condition_row,
    errors_md,
    figure,
    md_table,
    num,
    pct,
    service_bars,
    write_csv,
)

__all__ = ["figures_b", "tables_b", "write_b"]


def tables_b(res: dict[str, Any]) -> str:
    """Markdown tables of Experiment B with the paper's Table 2 beside ours."""
    names = [k for k, v in res.items() if isinstance(v, dict) and "completion_rate" in v]
    paper = res["paper"]
    out = [
        f"## Experiment B: logistics stress ({res['sut']} SUT, {res['runs']} runs a condition, "
        f"{res['physics']} physics)\n"
    ]
    rows = []
    for n in names:
        c = res[n]
        pp = paper.get(n, {})
        rows.append(
            [
                f"{n} (p = {c['interdiction_rate']:.0%})",
                pct(c["completion_rate"], 0),
                pct(pp.get("completion_rate"), 0),
                c["starvations"],
                pp.get("starvations", "—"),
                num(c["mttf_ticks"]),
                num(pp.get("mttf_ticks")),
                num(c["mean_fuel_on_arrival"]),
                num(pp.get("mean_fuel_on_arrival")),
            ]
        )
    out.append(
        md_table(
            [
                "condition",
                "completion",
                "paper",
                "starvations",
                "paper",
                "MTTF (ticks)",
                "paper",
                "fuel on arrival (%)",
                "paper",
            ],
            rows,
        )
        + "\n"
    )
    out.append(
        md_table(
            ["condition", "completed", "starved", "immobilized", "timeout"],
            [
                [
                    n,
                    res[n]["completed"],
                    res[n]["starvations"],
                    res[n]["immobilized"],
                    res[n]["timeouts"],
                ]
                for n in names
            ],
        )
        + "\n"
    )
    out.append("### Service request outcomes (paper Figure 4)\n")
    srows = []
    for n in names:
        c = res[n]
        pp = paper.get(n, {}).get("service", {})
        for key, label in (("service_check", "all (pooled)"), ("first_service_check", "first")):
            sc = c[key]
            srows.append(
                [
                    n,
                    label,
                    sc["requests"],
                    *[f"{pct(sc[k]['observed'])} ({sc[k]['k']})" for k in SERVICE_OUTCOMES],
                    " / ".join(pct(sc[k]["expected"], 0) for k in SERVICE_OUTCOMES),
                    " / ".join(pct(pp.get(k), 0) for k in SERVICE_OUTCOMES)
                    if key == "service_check"
                    else "—",
                    "yes" if sc["all_inside"] else "**no**",
                ]
            )
    out.append(
        md_table(
            [
                "condition",
                "requests counted",
                "n",
                "success",
                "denial",
                "latency",
                "configured (eq. 6)",
                "paper (S / D / L)",
                "inside 95% CI",
            ],
            srows,
        )
        + "\n"
    )
    out.append(
        "Pooled shares count every request (as the paper's Figure 4 does). They are biased by "
        "optional stopping: a DENIAL can starve a run and end its requests, while a SUCCESS "
        "lets it live to ask again. The first request of each run is one independent trial a "
        "run, so its shares are the unbiased test of eq. 6.\n"
    )
    out.append("### Shape checks\n")
    out.append(checks_md(res["checks"]) + "\n")
    if res.get("errors"):
        out.append(errors_md(res["errors"]))
    return "\n".join(out)


def figures_b(res: dict[str, Any], out_dir: Path) -> list[str]:
    """Figure 3 (endurance: outcomes, fuel on arrival, time to failure) and Figure 4 (service)."""
    eps = res["_episodes"]
    names = [k for k, v in res.items() if isinstance(v, dict) and "completion_rate" in v]
    colours = ["#2e8b57", "#c0392b", "#2c7fb8", "#7b3294", "#e08214"]
    fig, axes = figure(13.0, 4.0, ncols=3)
    ax = axes[0]
    outcomes = ("COMPLETED", "STARVED", "IMMOBILIZED", "TIMEOUT")
    xs = np.arange(len(outcomes))
    w = 0.8 / max(1, len(names))
    for j, n in enumerate(names):
        counts = [
            sum(1 for e in eps if e["condition"] == n and e["outcome"] == o) for o in outcomes
        ]
        ax.bar(xs + (j - (len(names) - 1) / 2) * w, counts, w, label=n, color=colours[j % 5])
    ax.set_xticks(xs, outcomes, fontsize=8)
    ax.set_ylabel("episodes")
    ax.set_title("mission outcomes")
    ax.legend(fontsize=8)
    ax = axes[1]
    bins = np.linspace(0, 100, 21)
    for j, n in enumerate(names):
        fuel = [
            e["fuel_on_arrival_pct"]
            for e in eps
            if e["condition"] == n
            and e["outcome"] == "COMPLETED"
            and e["fuel_on_arrival_pct"] is not None
        ]
        ax.hist(
            fuel,
            bins=bins,
            alpha=0.55,
            label=f"{n} (mean {np.mean(fuel):.1f}%)" if fuel else n,
            color=colours[j % 5],
        )
    ax.set_xlabel("fuel on arrival (% of tank)")
    ax.set_ylabel("completed runs")
    ax.set_title("fuel on arrival")
    ax.legend(fontsize=8)
    ax = axes[2]
    for j, n in enumerate(names):
        ticks = [
            e["ticks"]
            for e in eps
            if e["condition"] == n and e["outcome"] in ("STARVED", "IMMOBILIZED")
        ]
        if ticks:
            ax.hist(
                ticks,
                bins=15,
                alpha=0.55,
                color=colours[j % 5],
                label=f"{n}: {len(ticks)} failures, MTTF {np.mean(ticks):.0f}",
            )
    ax.set_xlabel("ticks to failure")
    ax.set_ylabel("failed runs")
    ax.set_title("time to failure (starved or immobilized)")
    if any(e["outcome"] in ("STARVED", "IMMOBILIZED") for e in eps):
        ax.legend(fontsize=8)
    fig.suptitle(f"Experiment B: logistics endurance ({res['sut']} SUT, n = {res['runs']} each)")
    fig.savefig(out_dir / "fig3_endurance.png")

    fig, ax = figure(6.4, 4.0)
    service_bars(ax, [(n, res[n]) for n in names])
    ax.set_title("Experiment B: service request outcomes")
    fig.savefig(out_dir / "fig4_service.png")
    return ["fig3_endurance.png", "fig4_service.png"]


def write_b(res: dict[str, Any], out_dir: Path) -> list[str]:
    """CSV, tables and figures of Experiment B; returns the files written."""
    names = [k for k, v in res.items() if isinstance(v, dict) and "completion_rate" in v]
    write_csv(out_dir / "episodes.csv", res["_episodes"])
    write_csv(out_dir / "conditions.csv", [condition_row(n, res[n]) for n in names])
    (out_dir / "tables.md").write_text(tables_b(res))
    return ["episodes.csv", "conditions.csv", "tables.md", *figures_b(res, out_dir)]
