"""Experiment A's report: the validity table beside the paper's Table 1, Figures 1 and 2."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from mjtestbed.enums import TerrainClass
from mjtestbed.experiments.report.common import (
    checks_md,
    errors_md,
    figure,
    md_table,
    pct,
    write_csv,
)

__all__ = ["CLASS_RGB", "class_rgb", "figures_a", "tables_a", "write_a"]

# Paper Figure 2 colours: red NO_GO, gold KEY_TERRAIN, green MOBILITY_CORRIDOR.
CLASS_RGB = {
    int(TerrainClass.NO_GO): (0.80, 0.15, 0.12),
    int(TerrainClass.KEY_TERRAIN): (0.95, 0.75, 0.10),
    int(TerrainClass.MOBILITY_CORRIDOR): (0.25, 0.62, 0.25),
}


def tables_a(res: dict[str, Any]) -> str:
    """Markdown tables of Experiment A with the paper's Table 1 beside ours."""
    p = res["paper"]
    main = res["levels"][0]
    out = [f"## Experiment A: initialization validity (θ_max = {res['slope_max_deg']:g}°)\n"]
    mob = res.get("mobility")
    if mob:
        rule = (
            "the paper's point classifier (eq. 1-4)"
            if mob["classifier"] == "point"
            else f"footprint classes ({mob['footprint_method']} slope within "
            f"{mob['footprint_radius_m']:g} m, {mob.get('edge_margin_m', 0):g} m from the edge)"
        )
        out.append(f"Spawns are judged and drawn on {rule}.\n")
    rows = [
        [
            "Random uniform",
            main["random"]["n"],
            main["random"]["invalid"],
            pct(main["random"]["failure_rate"]),
            pct(p["random_failure_rate"]),
        ],
        [
            "Terrain-aware",
            main["terrain_aware"]["n"],
            main["terrain_aware"]["invalid"],
            pct(main["terrain_aware"]["failure_rate"]),
            pct(p["terrain_aware_failure_rate"]),
        ],
    ]
    out.append(
        md_table(["method", "spawns", "invalid", "failure rate (ours)", "paper"], rows) + "\n"
    )
    out.append(
        f"C_free (traversable share of the map): ours {pct(main['traversable_fraction'])}, "
        f"paper {pct(p['traversable_fraction'])}.\n"
    )
    lvl_rows = []
    for lvl in res["levels"]:
        paper = (
            pct(p["random_failure_rate"])
            if lvl["slope_max_deg"] == 30
            else pct(p["random_failure_rate_45"])
            if lvl["slope_max_deg"] == 45
            else "—"
        )
        lvl_rows.append(
            [
                f"{lvl['slope_max_deg']:g}°",
                pct(lvl["traversable_fraction"]),
                pct(lvl["random"]["failure_rate"]),
                paper,
                pct(lvl["terrain_aware"]["failure_rate"]),
            ]
        )
    out.append(
        md_table(
            ["θ_max", "C_free", "random failure (ours)", "paper", "terrain-aware failure"],
            lvl_rows,
        )
        + "\n"
    )
    ph = res["physics"]
    if not ph.get("skipped"):
        out.append("### Beyond the paper: the same spawns in MuJoCo\n")
        prow = []
        for m, label in (
            ("random", "Random uniform"),
            ("terrain_aware", "Terrain-aware"),
            ("terrain_aware_clearance", "Terrain-aware, footprint clearance"),
        ):
            if m not in ph:
                continue
            b = ph[m]
            prow.append(
                [
                    label,
                    b["n"],
                    b["slid"],
                    b["immobilised"],
                    b["tipped"],
                    f"{b['failed']} ({pct(b['failure_rate'])})",
                    f"{b['on_no_go']['failed']}/{b['on_no_go']['n']}",
                    f"{b['on_traversable']['failed']}/{b['on_traversable']['n']}",
                ]
            )
        out.append(
            md_table(
                [
                    "method",
                    "probes",
                    "slid",
                    "immobilised",
                    "tipped",
                    "failed",
                    "failed on NO_GO",
                    "failed on traversable",
                ],
                prow,
            )
            + "\n"
        )
        out.append(
            f"Classifier and physics agree on {pct(ph['classifier_agreement'])} of the probes "
            "(NO_GO ⇔ failed).\n"
        )
    out.append("### Shape checks\n")
    out.append(checks_md(res["checks"]) + "\n")
    if res.get("errors"):
        out.append(errors_md(res["errors"]))
    return "\n".join(out)


def class_rgb(classes: np.ndarray) -> np.ndarray:
    """``(rows, cols)`` uint8 class codes to ``(rows, cols, 3)`` float RGB (Figure 2 colours)."""
    rgb = np.zeros((*classes.shape, 3), np.float32)
    for code, col in CLASS_RGB.items():
        rgb[classes == code] = col
    return rgb


def figures_a(res: dict[str, Any], out_dir: Path) -> list[str]:
    """Figure 1 (validity bars) and Figure 2 (spawn maps over the class map); physics bars."""
    from mjtestbed.experiments.a import analysis_of
    from mjtestbed.experiments.config import TerrainSpec
    from mjtestbed.terrain.mobility import MobilityConfig

    files = []
    p = res["paper"]
    fig, ax = figure(6.4, 4.0)
    levels = res["levels"]
    xs = np.arange(len(levels))
    w = 0.38
    rf = [lvl["random"]["failure_rate"] * 100 for lvl in levels]
    af = [lvl["terrain_aware"]["failure_rate"] * 100 for lvl in levels]
    ax.bar(xs - w / 2, rf, w, label="uniform random", color="#c0392b")
    ax.bar(xs + w / 2, af, w, label="terrain-aware", color="#2e8b57")
    for x, v in zip(xs, rf, strict=True):
        ax.text(x - w / 2, v + 1, f"{v:.1f}%", ha="center", fontsize=8)
    for x, v in zip(xs, af, strict=True):
        ax.text(x + w / 2, v + 1, f"{v:.1f}%", ha="center", fontsize=8)
    paper_pts = {30.0: p["random_failure_rate"], 45.0: p["random_failure_rate_45"]}
    px = [x - w / 2 for x, lvl in zip(xs, levels, strict=True) if lvl["slope_max_deg"] in paper_pts]
    py = [
        paper_pts[lvl["slope_max_deg"]] * 100 for lvl in levels if lvl["slope_max_deg"] in paper_pts
    ]
    ax.scatter(px, py, marker="D", color="black", zorder=3, label="paper (random)")
    ax.set_xticks(xs, [f"θ_max = {lvl['slope_max_deg']:g}°" for lvl in levels])
    ax.set_ylabel("validity failures (% of spawns on NO_GO)")
    ax.set_ylim(0, 105)
    ax.set_title(f"Experiment A: initialization validity (n = {levels[0]['random']['n']} each)")
    ax.legend(loc="upper right", fontsize=8)
    fig.savefig(out_dir / "fig1_validity.png")
    files.append("fig1_validity.png")

    spec = TerrainSpec(**res["terrain"])
    an = analysis_of(spec, res["slope_max_deg"], 80.0, MobilityConfig(**res.get("mobility", {})))
    hm = an.heightmap
    x0, y0, x1, y1 = hm.extent_m
    rgb = class_rgb(an.classes)
    step = max(1, max(rgb.shape[:2]) // 800)
    fig, axes = figure(11.0, 5.4, ncols=2)
    pts = res["_points"]
    for ax, (m, label) in zip(
        axes, (("random", "uniform random"), ("terrain_aware", "terrain-aware")), strict=True
    ):
        ax.imshow(rgb[::step, ::step], extent=(x0, x1, y0, y1), origin="upper")
        bad = np.asarray(pts[m]["cls"]) == int(TerrainClass.NO_GO)
        xs_, ys_ = np.asarray(pts[m]["x_m"]), np.asarray(pts[m]["y_m"])
        ax.scatter(xs_[~bad], ys_[~bad], s=5, c="white", edgecolors="black", linewidths=0.3)
        ax.scatter(xs_[bad], ys_[bad], s=9, c="black", marker="x", linewidths=0.7)
        ax.set_title(f"{label}: {int(bad.sum())} of {bad.size} on NO_GO")
        ax.set_xlabel("x east (m)")
        ax.set_ylabel("y north (m)")
    fig.suptitle(
        "Experiment A: spawns over the class map (red NO_GO, gold KEY_TERRAIN, "
        "green MOBILITY_CORRIDOR; × = invalid)"
    )
    fig.savefig(out_dir / "fig2_spawn_map.png")
    files.append("fig2_spawn_map.png")

    ph = res["physics"]
    if not ph.get("skipped"):
        fig, ax = figure(6.4, 4.0)
        groups = [
            ("random\non NO_GO", ph["random"]["on_no_go"]),
            ("random\non traversable", ph["random"]["on_traversable"]),
            ("terrain-aware", ph["terrain_aware"]["on_traversable"]),
        ]
        if "terrain_aware_clearance" in ph:
            groups.append(
                ("terrain-aware\n+ clearance", ph["terrain_aware_clearance"]["on_traversable"])
            )
        names = [g[0] for g in groups]
        failed = [g[1]["failed"] for g in groups]
        ok = [g[1]["n"] - g[1]["failed"] for g in groups]
        ax.bar(names, ok, color="#2e8b57", label="holds and climbs")
        ax.bar(names, failed, bottom=ok, color="#c0392b", label="slid, stalled or tipped")
        ax.set_ylabel("MuJoCo probes")
        ax.set_title("Experiment A in physics: does the vehicle hold and climb?")
        ax.legend(fontsize=8)
        fig.savefig(out_dir / "fig_a_physics.png")
        files.append("fig_a_physics.png")
    return files


def spawn_rows(points: dict[str, Any]) -> list[dict[str, Any]]:
    """One ``spawns.csv`` row per spawn of both sets (random, then terrain-aware)."""
    rows = []
    for m in ("random", "terrain_aware"):
        pts = points[m]
        for i in range(len(pts["x_m"])):
            rows.append(
                {
                    "method": m,
                    "i": i,
                    "x_m": pts["x_m"][i],
                    "y_m": pts["y_m"][i],
                    "slope_deg": pts["slope_deg"][i],
                    "cls": TerrainClass(pts["cls"][i]).name,
                }
            )
    return rows


def write_a(res: dict[str, Any], out_dir: Path) -> list[str]:
    """CSV, tables and figures of Experiment A; returns the files written."""
    rows = []
    for lvl in res["levels"]:
        for m in ("random", "terrain_aware"):
            rows.append(
                {
                    "slope_max_deg": lvl["slope_max_deg"],
                    "method": m,
                    "n": lvl[m]["n"],
                    "invalid": lvl[m]["invalid"],
                    "failure_rate": lvl[m]["failure_rate"],
                    "traversable_fraction": lvl["traversable_fraction"],
                }
            )
    write_csv(out_dir / "validity.csv", rows)
    write_csv(out_dir / "spawns.csv", spawn_rows(res["_points"]))
    files = ["validity.csv", "spawns.csv"]
    if res["_probes"]:
        write_csv(out_dir / "physics_probes.csv", res["_probes"])
        files.append("physics_probes.csv")
    (out_dir / "tables.md").write_text(tables_a(res))
    return [*files, "tables.md", *figures_a(res, out_dir)]
