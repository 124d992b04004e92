"""Experiment outputs: results JSON, CSV, markdown tables (paper beside ours), PNG figures and
``manifest.json`` (config, seed, versions, command)."""

from __future__ import annotations

import csv
import datetime as _dt
import json
import platform
import shlex
import subprocess
import sys
from collections.abc import Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from mjtestbed.enums import TerrainClass

# Paper Figure 2 colours: red NO_GO, gold KEY_TERRAIN, green MOBILITY_CORRIDOR.
CLASS_RGB = {
    int(TerrainClass.NO_GO): (0.80, 0.15, 0.12),
    int(TerrainClass.KEY_TERRAIN): (0.95, 0.75, 0.10),
    int(TerrainClass.MOBILITY_CORRIDOR): (0.25, 0.62, 0.25),
}
_VERSIONED = ("mjtestbed", "numpy", "scipy", "mujoco", "dm-control", "pydantic", "ray")


# --------------------------------------------------------------------------------------------
# generic writers
# --------------------------------------------------------------------------------------------
def public(result: dict[str, Any]) -> dict[str, Any]:
    """The result without its bulky private parts (keys starting with ``_``)."""
    return {k: v for k, v in result.items() if not k.startswith("_")}


def write_json(path: Path, obj: Any) -> None:
    """Write ``obj`` as indented JSON with a trailing newline."""
    path.write_text(json.dumps(obj, indent=2, sort_keys=False, allow_nan=False) + "\n")


def write_csv(path: Path, rows: Sequence[dict[str, Any]]) -> None:
    """Write dict rows (keys of the first row are the header)."""
    with path.open("w", newline="") as fh:
        if not rows:
            return
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow({k: _cell(v) for k, v in r.items()})


def _cell(v: Any) -> Any:
    if isinstance(v, float):
        return f"{v:.6g}"
    return "" if v is None else v


def md_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """A GitHub markdown table."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def pct(v: float | None, digits: int = 1) -> str:
    """``0.718 -> '71.8%'``; None -> 'n/a'."""
    return "n/a" if v is None else f"{100 * v:.{digits}f}%"


def num(v: float | None, digits: int = 1) -> str:
    """A number with ``digits`` decimals, or 'n/a'."""
    return "n/a" if v is None else f"{v:.{digits}f}"


def checks_md(checks: Sequence[dict[str, Any]]) -> str:
    """The shape checks as a table: PASS/FAIL, name, detail."""
    return md_table(
        ["check", "result", "detail"],
        [[c["name"], "PASS" if c["passed"] else "**FAIL**", c["detail"]] for c in checks],
    )


def versions() -> dict[str, str]:
    """Versions of Python, the platform and the packages that shape the results."""
    out = {"python": platform.python_version(), "platform": platform.platform()}
    for dist in _VERSIONED:
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out


def _git_commit() -> str | None:
    try:
        res = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            cwd=Path(__file__).resolve().parent,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return res.stdout.strip() or None if res.returncode == 0 else None


def manifest(
    name: str, config: dict[str, Any], *, run: dict[str, Any], command: Sequence[str] | None
) -> dict[str, Any]:
    """The ``manifest.json`` of an experiment run."""
    return {
        "experiment": name,
        "seed": config.get("seed"),
        "config": config,
        "run": run,
        "command": shlex.join(command if command is not None else ["mjtestbed", *sys.argv[1:]]),
        "versions": versions(),
        "git_commit": _git_commit(),
        "created_utc": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
    }


def _figure(width: float, height: float, ncols: int = 1):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=110, layout="constrained")
    axes = fig.subplots(1, ncols)
    return fig, axes


# --------------------------------------------------------------------------------------------
# Experiment A
# --------------------------------------------------------------------------------------------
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
    fig, ax = _figure(6.4, 4.0)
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
    fig, axes = _figure(11.0, 5.4, ncols=2)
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
        fig, ax = _figure(6.4, 4.0)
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
    spawn_rows = []
    for m in ("random", "terrain_aware"):
        pts = res["_points"][m]
        for i in range(len(pts["x_m"])):
            spawn_rows.append(
                {
                    "method": m,
                    "i": i,
                    "x_m": pts["x_m"][i],
                    "y_m": pts["y_m"][i],
                    "slope_deg": pts["slope_deg"][i],
                    "cls": TerrainClass(pts["cls"][i]).name,
                }
            )
    write_csv(out_dir / "spawns.csv", spawn_rows)
    files = ["validity.csv", "spawns.csv"]
    if res["_probes"]:
        write_csv(out_dir / "physics_probes.csv", res["_probes"])
        files.append("physics_probes.csv")
    (out_dir / "tables.md").write_text(tables_a(res))
    return [*files, "tables.md", *figures_a(res, out_dir)]


# --------------------------------------------------------------------------------------------
# Experiment B
# --------------------------------------------------------------------------------------------
_SVC = ("success", "denial", "latency")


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
                    *[f"{pct(sc[k]['observed'])} ({sc[k]['k']})" for k in _SVC],
                    " / ".join(pct(sc[k]["expected"], 0) for k in _SVC),
                    " / ".join(pct(pp.get(k), 0) for k in _SVC) if key == "service_check" else "—",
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
    return "\n".join(out)


def figures_b(res: dict[str, Any], out_dir: Path) -> list[str]:
    """Figure 3 (endurance: outcomes, fuel on arrival, time to failure) and Figure 4 (service)."""
    eps = res["_episodes"]
    names = [k for k, v in res.items() if isinstance(v, dict) and "completion_rate" in v]
    colours = ["#2e8b57", "#c0392b", "#2c7fb8", "#7b3294", "#e08214"]
    fig, axes = _figure(13.0, 4.0, ncols=3)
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

    fig, ax = _figure(6.4, 4.0)
    _service_bars(ax, [(n, res[n]) for n in names])
    ax.set_title("Experiment B: service request outcomes")
    fig.savefig(out_dir / "fig4_service.png")
    return ["fig3_endurance.png", "fig4_service.png"]


def _service_bars(
    ax: Any, conds: Sequence[tuple[str, dict[str, Any]]], *, show_p: bool = True
) -> None:
    """Stacked observed shares per condition, with the configured (eq. 6) boundaries as ticks."""
    cols = {"success": "#2e8b57", "denial": "#c0392b", "latency": "#e0a800"}
    xs = np.arange(len(conds))
    bottom = np.zeros(len(conds))
    exp_bottom = np.zeros(len(conds))
    for k, col in cols.items():
        vals = np.array([c["service_check"][k]["observed"] * 100 for _, c in conds])
        ax.bar(xs, vals, 0.6, bottom=bottom, color=col, label=k)
        for x, b, v in zip(xs, bottom, vals, strict=True):
            if v > 3:
                ax.text(x, b + v / 2, f"{v:.0f}%", ha="center", va="center", fontsize=7)
        bottom += vals
        exp_bottom += np.array([c["service_check"][k]["expected"] * 100 for _, c in conds])
        if k != "latency":
            ax.hlines(
                exp_bottom,
                xs - 0.34,
                xs + 0.34,
                colors="black",
                linestyles="dashed",
                lw=1,
                label="configured (eq. 6)" if k == "success" else None,
            )
    ax.set_xticks(
        xs,
        [
            f"{n}\n(p = {c['interdiction_rate']:.0%}, {c['service_check']['requests']} req)"
            if show_p
            else f"{n}\n{c['service_check']['requests']} req"
            for n, c in conds
        ],
        fontsize=7,
    )
    ax.set_ylabel("share of service requests (%)")
    ax.set_ylim(0, 100)
    ax.legend(fontsize=7, loc="lower left")


def write_b(res: dict[str, Any], out_dir: Path) -> list[str]:
    """CSV, tables and figures of Experiment B; returns the files written."""
    names = [k for k, v in res.items() if isinstance(v, dict) and "completion_rate" in v]
    write_csv(out_dir / "episodes.csv", res["_episodes"])
    write_csv(out_dir / "conditions.csv", [_condition_row(n, res[n]) for n in names])
    (out_dir / "tables.md").write_text(tables_b(res))
    return ["episodes.csv", "conditions.csv", "tables.md", *figures_b(res, out_dir)]


def _condition_row(name: str, c: dict[str, Any]) -> dict[str, Any]:
    row = {"condition": name}
    row.update({k: v for k, v in c.items() if k not in ("service", "service_check")})
    for k in ("success", "denial", "latency"):
        row[f"service_{k}"] = c["service"][k]
        row[f"service_{k}_share"] = c["service_check"][k]["observed"]
        row[f"service_{k}_ci_low"] = c["service_check"][k]["ci_low"]
        row[f"service_{k}_ci_high"] = c["service_check"][k]["ci_high"]
    return row


# --------------------------------------------------------------------------------------------
# sensitivity
# --------------------------------------------------------------------------------------------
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
                    " / ".join(pct(sc[k]["observed"], 0) for k in _SVC),
                    "yes" if sc["all_inside"] else "**no**",
                    fc["requests"],
                    " / ".join(pct(fc[k]["observed"], 0) for k in _SVC),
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
    return "\n".join(out)


def figures_sensitivity(res: dict[str, Any], out_dir: Path) -> list[str]:
    """The three sweeps as curves, with the paper's points where it gives them."""
    fig, axes = _figure(14.0, 4.0, ncols=3)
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

    fig, axes = _figure(12.0, 4.0, ncols=len(res["interdiction_sweep"]))
    axes = np.atleast_1d(axes)
    for ax, (sut, rows) in zip(axes, res["interdiction_sweep"].items(), strict=True):
        _service_bars(ax, [(f"{r['interdiction_rate']:.0%}", r) for r in rows], show_p=False)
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
        rows += [_condition_row(sut, r) for r in rs]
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


_WRITERS = {"a": write_a, "b": write_b, "sensitivity": write_sensitivity}


def write_outputs(
    name: str,
    res: dict[str, Any],
    out_dir: Path,
    *,
    config: dict[str, Any],
    run: dict[str, Any],
    command: Sequence[str] | None = None,
) -> list[str]:
    """Write everything an experiment produces into ``out_dir``.

    Args:
        name: ``a``, ``b`` or ``sensitivity``.
        res: the experiment's result (with its private ``_`` parts).
        out_dir: the output folder (created).
        config: the effective config (``model_dump(mode="json")``).
        run: how it ran (workers, backend, physics, resume, wall_s).
        command: the command line (default: this process's).

    Returns:
        The files written, relative to ``out_dir``.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / "results.json", public(res))
    files = ["results.json", *_WRITERS[name](res, out_dir)]
    write_json(out_dir / "manifest.json", manifest(name, config, run=run, command=command))
    return [*files, "manifest.json"]
