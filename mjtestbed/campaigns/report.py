"""A campaign's ``report.md`` and figures: robustness over evaluations, failure map, parameter
importance, failure modes and the ranked counterexamples."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mjtestbed.campaigns.space import ScenarioSpace
from mjtestbed.experiments.report.common import md_table

TOP_CASES = 10
MIN_PER_BIN = 10


def _numeric(space: ScenarioSpace, rows: Sequence[dict[str, Any]]) -> dict[str, np.ndarray]:
    """Each parameter as numbers: its value, or a choice's index among the choices."""
    out = {}
    for p in space.parameters:
        vals = [r["params"][p.name] for r in rows]
        if p.type == "choice":
            out[p.name] = np.array([list(p.choices).index(v) for v in vals], dtype=float)
        else:
            out[p.name] = np.array(vals, dtype=float)
    return out


def importance(
    space: ScenarioSpace,
    rows: Sequence[dict[str, Any]],
    bins: int = 10,
    *,
    target: str = "robustness",
) -> dict[str, float]:
    """First-order importance of each parameter: the correlation ratio η² of the robustness ranks.

    η² = Var(E[rank | bin of x]) / Var(rank), with up to ``bins`` equal-count bins of x holding
    at least :data:`MIN_PER_BIN` cases each (or one bin per choice); about 0 when x tells
    nothing about the robustness, 1 when it fixes it (small samples bias it up by roughly
    bins / cases). Ranks keep infinite robustness values usable. NaN below two bins.

    ``target="violation"`` explains the violation indicator ``robustness < 0`` instead: which
    parameters decide *whether* a case fails rather than by how much it passes.
    """
    bins = min(bins, len(rows) // MIN_PER_BIN)
    if bins < 2:
        return {p.name: math.nan for p in space.parameters}
    rob = np.array([r["robustness"] for r in rows], dtype=float)
    if target == "violation":
        ranks = (rob < 0).astype(float)
    else:
        ranks = np.argsort(np.argsort(rob, kind="stable"), kind="stable").astype(float)
    total = ranks.var()
    out = {}
    for name, x in _numeric(space, rows).items():
        if total == 0:
            out[name] = 0.0
            continue
        uniq = np.unique(x)
        if uniq.size <= bins and uniq.size * MIN_PER_BIN <= x.size:
            labels = np.searchsorted(uniq, x)
        else:
            edges = np.quantile(x, np.linspace(0, 1, bins + 1)[1:-1])
            labels = np.searchsorted(edges, x, side="right")
        means = np.zeros_like(ranks)
        for lab in np.unique(labels):
            sel = labels == lab
            means[sel] = ranks[sel].mean()
        out[name] = float(means.var() / total)
    return out


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _figures(
    out_dir: Path,
    space: ScenarioSpace,
    rows: Sequence[dict[str, Any]],
    imp: dict[str, float],
    imp_fail: dict[str, float],
) -> list[str]:
    from matplotlib.figure import Figure

    files = []
    rob = np.array([r["robustness"] for r in rows], dtype=float)
    finite = np.isfinite(rob)
    idx = np.arange(1, rob.size + 1)
    fig = Figure(figsize=(7, 3.2), dpi=110, layout="constrained")
    ax = fig.subplots()
    bad = rob < 0
    ax.scatter(idx[~bad & finite], rob[~bad & finite], s=8, c="tab:blue", label="satisfied")
    ax.scatter(
        idx[bad & finite], rob[bad & finite], s=14, c="tab:red", marker="x", label="violated"
    )
    running = np.minimum.accumulate(np.where(finite, rob, np.nan_to_num(rob)))
    ax.step(idx, running, where="post", c="k", lw=1, label="lowest so far")
    ax.axhline(0, c="grey", lw=0.8, ls="--")
    ax.set_yscale("symlog", linthresh=1.0)
    ax.set_xlabel("evaluation")
    ax.set_ylabel("robustness (symlog)")
    ax.legend(loc="best", fontsize=8)
    fig.savefig(out_dir / "robustness.png")
    files.append("robustness.png")

    # the failure map shows the parameters that decide failing, when there are failures
    key = imp_fail if np.any(rob < 0) and any(math.isfinite(v) for v in imp_fail.values()) else imp
    order = sorted(key, key=lambda k: (-(key[k] if math.isfinite(key[k]) else -1), k))
    num = _numeric(space, rows)
    fig = Figure(figsize=(5.5, 4.4), dpi=110, layout="constrained")
    ax = fig.subplots()
    xname = order[0]
    yname = order[1] if len(order) > 1 else None
    x = num[xname]
    y = num[yname] if yname else np.zeros_like(x)
    span = max(1.0, float(np.nanmax(np.abs(rob[finite]))) if finite.any() else 1.0)
    sc = ax.scatter(
        x[~bad],
        y[~bad],
        c=np.clip(rob[~bad], -span, span),
        cmap="RdBu",
        vmin=-span,
        vmax=span,
        s=12,
    )
    ax.scatter(x[bad], y[bad], c="k", marker="x", s=22, label="violation")
    fig.colorbar(sc, ax=ax, label="robustness")
    pm = {p.name: p for p in space.parameters}

    def label(name: str) -> str:
        u = pm[name].unit
        return f"{name} ({pm[name].key}{', ' + u if u else ''})"

    ax.set_xlabel(label(xname))
    ax.set_ylabel(label(yname) if yname else "")
    if bad.any():
        ax.legend(loc="best", fontsize=8)
    fig.savefig(out_dir / "failure_map.png")
    files.append("failure_map.png")

    fig = Figure(figsize=(5.5, 0.7 + 0.45 * len(order)), dpi=110, layout="constrained")
    ax = fig.subplots()
    pos = np.arange(len(order))[::-1]
    for shift, d, colour, what in (
        (0.2, imp, "tab:purple", "robustness ranks"),
        (-0.2, imp_fail, "tab:red", "violation (yes/no)"),
    ):
        vals = [d[k] if math.isfinite(d[k]) else 0.0 for k in order]
        ax.barh(pos + shift, vals, height=0.38, color=colour, label=what)
    ax.set_yticks(pos, order)
    ax.set_xlim(0, 1)
    ax.set_xlabel("importance η²")
    ax.legend(fontsize=8, loc="lower right")
    fig.savefig(out_dir / "importance.png")
    files.append("importance.png")

    modes: dict[str, int] = {}
    for r in rows:
        if r["violated"] is not None:
            modes[r["mode"]] = modes.get(r["mode"], 0) + 1
    if modes:
        fig = Figure(figsize=(6, 0.6 + 0.4 * len(modes)), dpi=110, layout="constrained")
        ax = fig.subplots()
        names = sorted(modes, key=lambda k: modes[k])
        ax.barh(names, [modes[k] for k in names], color="tab:red")
        ax.set_xlabel("violating cases")
        fig.savefig(out_dir / "modes.png")
        files.append("modes.png")
    return files


def write_report(
    out_dir: Path, space: ScenarioSpace, summary: dict[str, Any], rows: Sequence[dict[str, Any]]
) -> list[str]:
    """Write ``report.md`` and its figures into ``out_dir``; returns the file names."""
    imp = importance(space, rows)
    imp_fail = importance(space, rows, target="violation")
    files = _figures(out_dir, space, rows, imp, imp_fail) if rows else []
    p = summary["p_violation"]
    lines = [
        f"# Campaign: {space.name} ({summary['method']})",
        "",
        space.description,
        "",
        f"- evaluations: {summary['evaluations']} (budget {summary['budget']}, seed "
        f"{summary['seed']})",
        f"- violations: {summary['violations']}; first after {summary['first_violation']} "
        "evaluation(s)"
        if summary["first_violation"]
        else "- violations: 0",
        f"- lowest robustness: {_fmt(summary['min_robustness'])}",
    ]
    if summary.get("errors"):
        keys = ", ".join(f"`{e['key']}`" for e in summary["error_rows"][:10])
        lines.append(
            f"- **{summary['errors']} case(s) raised (ERROR rows)**: {keys}; excluded from every "
            "figure and estimate here, tracebacks in `errors.log`; `--resume --retry-errors` "
            "reruns them"
        )
    if p["estimate"] is not None:
        lines.append(
            f"- P(violation) = {p['estimate']:.4g}, 95 % CI [{p['ci_low']:.4g}, "
            f"{p['ci_high']:.4g}] ({p['method']})"
        )
    elif p["ci_high"] is not None:
        lines.append(
            f"- P(violation): no estimate; 95 % bound [{p['ci_low']:.4g}, {p['ci_high']:.4g}] "
            f"({p['method']})"
        )
    else:
        lines.append(f"- P(violation): {p['method']}")
    if p.get("warning"):
        lines.append(f"- **warning**: {p['warning']}")
    lines += ["", "## Requirements", ""]
    lines.append(
        md_table(
            ["name", "formula"], [[r["name"], f"`{r['formula']}`"] for r in summary["requirements"]]
        )
    )
    lines += ["", "## Parameters", ""]
    lines.append(
        md_table(
            ["name", "key", "distribution", "range", "unit", "η² robustness", "η² violation"],
            [
                [
                    q.name,
                    f"`{q.key}`",
                    q.distribution,
                    ", ".join(map(str, q.choices))
                    if q.choices
                    else (
                        f"[{q.low}, {q.high}]"
                        if q.distribution == "uniform"
                        else f"N({q.mean}, {q.std}²) in [{q.low}, {q.high}]"
                    ),
                    q.unit,
                    _fmt(imp[q.name]),
                    _fmt(imp_fail[q.name]),
                ]
                for q in space.parameters
            ],
        )
    )
    lines += ["", "## Figures", ""]
    captions = {
        "robustness.png": "Robustness of each evaluation and the lowest so far (below 0: "
        "violation).",
        "failure_map.png": "Failure map over the two most influential parameters (for the "
        "violations, when there are any).",
        "importance.png": "Parameter importance: η² of the robustness ranks and of the "
        "violation indicator.",
        "modes.png": "Failure modes of the violating cases.",
    }
    for f in files:
        lines += [f"![{captions[f]}]({f})", "", f"*{captions[f]}*", ""]
    lines += ["## Failure modes", ""]
    if summary["modes"]:
        lines.append(md_table(["mode", "cases"], [[k, v] for k, v in summary["modes"].items()]))
    else:
        lines.append("No violation found.")
    lines += ["", "## Counterexamples (lowest robustness first)", ""]
    bad = sorted(
        (r for r in rows if r["violated"] is not None), key=lambda r: (r["robustness"], r["index"])
    )[:TOP_CASES]
    if bad:
        names = [q.name for q in space.parameters]
        lines.append(
            md_table(
                ["rank", "case", "robustness", "violated", "outcome", "mode", *names],
                [
                    [
                        i + 1,
                        f"[{r['case_file']}]({r['case_file']})",
                        _fmt(r["robustness"]),
                        r["violated"],
                        r["outcome"],
                        r["mode"],
                        *[_fmt(r["params"][n]) for n in names],
                    ]
                    for i, r in enumerate(bad)
                ],
            )
        )
        lines += [
            "",
            "Replay one (same outcome and robustness, bit for bit):",
            "",
            "```bash",
            f"mjtestbed episode run --case {summary['out']}/{bad[0]['case_file']} "
            "--record case.rrd",
            "```",
        ]
    else:
        lines.append("None.")
    (out_dir / "report.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    return ["report.md", *files]
