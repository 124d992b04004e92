"""Experiment C's report: the logistics planners' figures per terrain and threat density,
with intervals."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from mjtestbed.experiments.report.common import (
    checks_md,
    errors_md,
    figure,
    md_table,
    num,
    write_csv,
)

__all__ = ["figures_c", "tables_c", "terrain_line", "write_c"]


def _ci(m: dict[str, Any], digits: int = 2, scale: float = 1.0) -> str:
    """``0.62 [0.51, 0.73]`` of a :func:`~mjtestbed.experiments.stats.mean_ci` (— when empty)."""
    if m["mean"] is None:
        return "—"
    if m["ci_low"] is None:
        return num(m["mean"] * scale, digits)
    lo, hi = m["ci_low"] * scale, m["ci_high"] * scale
    return f"{num(m['mean'] * scale, digits)} [{num(lo, digits)}, {num(hi, digits)}]"


def terrain_line(t: dict[str, Any]) -> str:
    """``jacksboro: jacksboro_fault_dem.tif, bbox (W, S, E, N) lonlat, 0.89 x 0.93 km (150 x 155
    posts)`` of a results terrain, east by north (``the episode's own map`` without a file)."""
    if t["file"] is None:
        return f"{t['name']}: the episode's own map"
    where = f"bbox {tuple(t['bbox'])} {t['bbox_crs']}" if t["bbox"] is not None else "whole file"
    line = f"{t['name']}: {Path(t['file']).name}, {where}"
    ao = t.get("ao") or {}
    if ao.get("size_km"):
        (w, h), (rows, cols) = ao["size_km"], ao["grid"]
        line += f", {w:.2f} x {h:.2f} km ({cols} x {rows} posts)"
    return line


def tables_c(res: dict[str, Any]) -> str:
    """Markdown tables of Experiment C: per terrain one row per condition, then the paired
    comparisons."""
    out = [
        f"## Experiment C: logistics stress ({res['physics']} physics, "
        f"{'paired' if res['paired'] else 'unpaired'})\n",
        "Unit completion is the mean over runs of the share of manoeuvre units that arrive; "
        "brackets are 95 % intervals (Student t over runs; the wait's over rendezvous).\n",
    ]
    for t in res["terrains"]:
        threat = t["threat"]
        out.append(f"### {terrain_line(t)} ({t['runs']} runs a condition)\n")
        out.append(
            f"Threats: radius {threat['radius_m']:g} m, {threat['hazard_per_s']:g} "
            "interdictions per second of exposure, drawn on the map.\n"
        )
        rows = [
            [
                c["threats"],
                c["planner"],
                c["runs"],
                _ci(c["unit_completion"], 1, 100.0) + " %",
                c["starvations"],
                c["units_interdicted"],
                c["units_stuck"],
                c["units_timeout"],
                f"{c['tankers_lost']} / {c['tankers']}",
                _ci(c["fuel_delivered_pct"], 0),
                _ci(c["wait_s"], 1),
                c["denials"],
            ]
            for c in res["conditions"]
            if c["terrain"] == t["name"]
        ]
        out.append(
            md_table(
                [
                    "threats",
                    "planner",
                    "runs",
                    "unit completion",
                    "starved",
                    "interdicted",
                    "stuck",
                    "timed out",
                    "tankers lost",
                    "fuel delivered (% of a tank, per run)",
                    "wait at rendezvous (s)",
                    "denials",
                ],
                rows,
            )
            + "\n"
        )
    if res["comparisons"]:
        out.append("### Paired differences in unit completion\n")
        out.append(
            md_table(
                ["terrain", "threats", "planner", "minus", "difference", "interval excludes 0"],
                [
                    [
                        c["terrain"],
                        c["threats"],
                        c["planner"],
                        c["against"],
                        _ci(c["unit_completion_difference"], 1, 100.0) + " pp",
                        "yes" if c["unit_completion_difference"]["excludes_zero"] else "no",
                    ]
                    for c in res["comparisons"]
                ],
            )
            + "\n"
        )
    out.append(checks_md(res["checks"]))
    out.append(errors_md(res["errors"]))
    return "\n".join(out)


def _bars(cis: list[dict[str, Any]]) -> tuple[list[float], list[float], list[float]]:
    """Means (in %) and the error bars below and above them of a list of intervals."""
    ys, below, above = [], [], []
    for m in cis:
        y = 100.0 * (m["mean"] or 0.0)
        ys.append(y)
        below.append(y - 100.0 * (m["ci_low"] if m["ci_low"] is not None else m["mean"] or 0.0))
        above.append(100.0 * (m["ci_high"] if m["ci_high"] is not None else m["mean"] or 0.0) - y)
    return ys, below, above


def figures_c(res: dict[str, Any], out_dir: Path) -> list[str]:
    """Unit completion and tankers lost against the threat density, one line per planner and
    one row of panels per terrain."""
    terrains = res["terrains"]
    fig, axes = figure(9.0, 3.4 * len(terrains), ncols=2, nrows=len(terrains))
    for (ax1, ax2), t in zip(np.asarray(axes).reshape(len(terrains), 2), terrains, strict=True):
        for planner in res["planners"]:
            rows = [
                c for c in res["conditions"] if (c["planner"], c["terrain"]) == (planner, t["name"])
            ]
            xs = [c["threats"] for c in rows]
            for ax, key in ((ax1, "unit_completion"), (ax2, "tanker_loss")):
                ys, below, above = _bars([c[key] for c in rows])
                ax.errorbar(xs, ys, yerr=[below, above], marker="o", capsize=3, label=planner)
        for ax, what in ((ax1, "unit completion (%)"), (ax2, "tankers lost (%)")):
            ax.set(xlabel="threats on the map", ylabel=what, ylim=(0, 105))
            ax.set_xticks(res["threat_densities"])
        ax1.set_title(f"{t['name']}: manoeuvre units that arrive")
        ax2.set_title(f"{t['name']}: tankers lost")
        ax1.legend()
    fig.savefig(out_dir / "fig_c_logistics.png")
    return ["fig_c_logistics.png"]


def write_c(res: dict[str, Any], out_dir: Path) -> list[str]:
    """CSV, tables and figures of Experiment C; returns the files written."""
    write_csv(out_dir / "episodes.csv", res["_episodes"])
    flat = []
    for c in res["conditions"]:
        row = {k: v for k, v in c.items() if not isinstance(v, dict)}
        for key in ("unit_completion", "tanker_loss", "fuel_delivered_pct", "wait_s"):
            for part in ("mean", "ci_low", "ci_high"):
                row[f"{key}_{part}"] = c[key][part]
        flat.append(row)
    write_csv(out_dir / "conditions.csv", flat)
    (out_dir / "tables.md").write_text(tables_c(res))
    return ["episodes.csv", "conditions.csv", "tables.md", *figures_c(res, out_dir)]
