"""The sensitivity report: the θ_max, key-terrain and interdiction sweeps beside the
paper's figures."""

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

__all__ = ["figures_sensitivity", "tables_sensitivity", "write_sensitivity"]


def tables_sensitivity(res: dict[str, Any]) -> str:
    """Markdown tables of the sweeps with the paper's figures beside ours."""
    t3 = res["paper"]["table3"]
    out = ["## Sensitivity: θ_max (slope threshold)\n"]
    out.append(
        md_table(
            ["θ_max", "C_free", "random-spawn failure", "paper", "KEY_TERRAIN share"],
            [
                [
                    f"{r['slope_max_deg']:g}°",
                    pct(r["traversable_fraction"]),
                    pct(r["random_failure_rate"]),
                    {30.0: "71.8%", 45.0: "25.8%"}.get(r["slope_max_deg"], "—"),
                    pct(r["key_fraction"]),
                ]
                for r in res["slope_sweep"]
            ],
        )
        + "\n"
    )
    out.append("## Sensitivity: key-terrain percentile (θ_max = 30°)\n")
    out.append(
        md_table(
            ["percentile", "P_k (m)", "KEY_TERRAIN share of map", "paper", "corridor share"],
            [
                [
                    f"P{r['key_percentile']:g}",
                    num(r["key_threshold_m"]),
                    pct(r["key_fraction"], 2),
                    pct(res["paper"]["key_p95_fraction"]) if r["key_percentile"] == 95 else "—",
                    pct(r["corridor_fraction"]),
                ]
                for r in res["key_sweep"]
            ],
        )
        + "\n"
    )
    sweep = res["interdiction_sweep"]
    suts = list(sweep)
    out.append(
        f"## Sensitivity: interdiction rate (paper Table 3; {res['runs']} runs a cell, "
        f"{res['physics']} physics)\n"
    )
    header = ["interdiction"]
    for s in suts:
        header += [f"{s} completion", f"{s} failures", f"{s} fuel on arrival"]
    header += ["paper completion", "paper failures", "paper fuel"]
    rows = []
    for i, r0 in enumerate(sweep[suts[0]]):
        p = r0["interdiction_rate"]
        row = [pct(p, 0)]
        for s in suts:
            r = sweep[s][i]
            row += [pct(r["completion_rate"], 0), r["failures"], num(r["mean_fuel_on_arrival"])]
        j = next((k for k, q in enumerate(t3["interdiction_rate"]) if abs(q - p) < 1e-9), None)
        row += (
            [
                pct(t3["completion_rate"][j], 0),
                t3["failures"][j],
                num(t3["mean_fuel_on_arrival"][j]),
            ]
            if j is not None
            else ["—", "—", "—"]
        )
        rows.append(row)
    out.append(md_table(header, rows) + "\n")
    out.append("### Failure modes and service outcomes\n")
    frows = []
    for s in suts:
        for r in sweep[s]:
            sc = r["service_check"]
            fc = r["first_service_check"]
            frows.append(
                [
                    s,
                    pct(r["interdiction_rate"], 0),
                    r["starvations"],
                    r["immobilized"],
                    r["timeouts"],
                    num(r["mttf_ticks"]),
                    sc["requests"],
                    " / ".join(pct(sc[k]["observed"], 0) for k in SERVICE_OUTCOMES),
                    "yes" if sc["all_inside"] else "**no**",
                    fc["requests"],
                    " / ".join(pct(fc[k]["observed"], 0) for k in SERVICE_OUTCOMES),
                    "yes" if fc["all_inside"] else "**no**",
                ]
            )
    out.append(
        md_table(
            [
                "SUT",
                "p",
                "starved",
                "immobilized",
                "timeout",
                "MTTF",
                "requests",
                "S / D / L (pooled)",
                "inside 95% CI",
                "runs asking",
                "S / D / L (first request)",
                "inside 95% CI",
            ],
            frows,
        )
        + "\n"
    )
    out.append("### Shape checks\n")
    out.append(checks_md(res["checks"]) + "\n")
    if res.get("errors"):
        out.append(errors_md(res["errors"]))
    return "\n".join(out)


def figures_sensitivity(res: dict[str, Any], out_dir: Path) -> list[str]:
    """The three sweeps as curves, with the paper's points where it gives them."""
    fig, axes = figure(14.0, 4.0, ncols=3)
    s = res["slope_sweep"]
    th = [r["slope_max_deg"] for r in s]
    ax = axes[0]
    ax.plot(th, [r["traversable_fraction"] * 100 for r in s], "o-", label="C_free (ours)")
    ax.plot(th, [r["random_failure_rate"] * 100 for r in s], "s--", label="random-spawn failure")
    ax.scatter([30, 30, 45], [27.6, 71.8, 25.8], marker="D", color="black", zorder=3, label="paper")
    ax.set_xlabel("θ_max (°)")
    ax.set_ylabel("% of map / % of spawns")
    ax.set_title("slope threshold")
    ax.legend(fontsize=8)
    ax = axes[1]
    k = res["key_sweep"]
    ax.plot(
        [r["key_percentile"] for r in k],
        [r["key_fraction"] * 100 for r in k],
        "o-",
        label="KEY_TERRAIN share (ours)",
    )
    ax.scatter(
        [95],
        [res["paper"]["key_p95_fraction"] * 100],
        marker="D",
        color="black",
        zorder=3,
        label="paper (P95)",
    )
    ax.set_xlabel("key-terrain percentile k")
    ax.set_ylabel("% of map")
    ax.set_title("key-terrain scarcity")
    ax.legend(fontsize=8)
    ax = axes[2]
    for sut, rows in res["interdiction_sweep"].items():
        ax.plot(
            [r["interdiction_rate"] * 100 for r in rows],
            [r["completion_rate"] * 100 for r in rows],
            "o-",
            label=sut,
        )
    t3 = res["paper"]["table3"]
    ax.plot(
        [p * 100 for p in t3["interdiction_rate"]],
        [c * 100 for c in t3["completion_rate"]],
        "D:",
        color="black",
        label="paper (baseline)",
    )
    ax.set_xlabel("interdiction rate (%)")
    ax.set_ylabel("mission completion (%)")
    ax.set_ylim(0, 105)
    ax.set_title("interdiction (Table 3)")
    ax.legend(fontsize=8)
    fig.suptitle("Sensitivity analysis")
    fig.savefig(out_dir / "fig_sensitivity.png")

    fig, axes = figure(12.0, 4.0, ncols=len(res["interdiction_sweep"]))
    axes = np.atleast_1d(axes)
    for ax, (sut, rows) in zip(axes, res["interdiction_sweep"].items(), strict=True):
        service_bars(ax, [(f"{r['interdiction_rate']:.0%}", r) for r in rows], show_p=False)
        ax.set_xlabel("interdiction rate p (all requests pooled)")
        ax.set_title(f"{sut}: service outcomes by interdiction rate")
    fig.savefig(out_dir / "fig_sensitivity_service.png")
    return ["fig_sensitivity.png", "fig_sensitivity_service.png"]


def write_sensitivity(res: dict[str, Any], out_dir: Path) -> list[str]:
    """CSV, tables and figures of the sweeps; returns the files written."""
    write_csv(out_dir / "slope_sweep.csv", res["slope_sweep"])
    write_csv(out_dir / "key_sweep.csv", res["key_sweep"])
    rows = []
    for sut, rs in res["interdiction_sweep"].items():
        rows += [condition_row(sut, r) for r in rs]
    write_csv(out_dir / "interdiction_sweep.csv", rows)
    write_csv(out_dir / "episodes.csv", res["_episodes"])
    (out_dir / "tables.md").write_text(tables_sensitivity(res))
    return [
        "slope_sweep.csv",
        "key_sweep.csv",
        "interdiction_sweep.csv",
        "episodes.csv",
        "tables.md",
        *figures_sensitivity(res, out_dir),
    ]
