"""What every experiment report shares: JSON/CSV/markdown writers, number formats, the run
manifest (config, seed, versions, commit) and the plotting helpers of more than one report."""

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

from mjtestbed.experiments.stats import NOT_JUDGED

__all__ = [
    "SERVICE_OUTCOMES",
    "checks_md",
    "condition_row",
    "errors_md",
    "figure",
    "git_commit",
    "manifest",
    "md_table",
    "num",
    "pct",
    "public",
    "service_bars",
    "versions",
    "write_csv",
    "write_json",
]

_VERSIONED = ("mjtestbed", "numpy", "scipy", "mujoco", "dm-control", "pydantic", "ray")


def public(result: dict[str, Any]) -> dict[str, Any]:
    """The result without its bulky private parts (keys starting with ``_``)."""
    return {k: v for k, v in result.items() if not k.startswith("_")}


def write_json(path: Path, obj: Any) -> None:
    """Write ``obj`` as indented JSON with a trailing newline."""
    path.write_text(json.dumps(obj, indent=2, sort_keys=False, allow_nan=False) + "\n")


def write_csv(path: Path, rows: Sequence[dict[str, Any]]) -> None:
    """Write dict rows (keys of the first row are the header)."""
    with path.open("w", newline="") as fh:
        write_csv_rows(fh, rows)


def write_csv_rows(fh: Any, rows: Sequence[dict[str, Any]], *, header: bool = True) -> None:
    """Write dict rows to an open text file as :func:`write_csv` does (floats to 6 digits)."""
    if not rows:
        return
    w = csv.DictWriter(fh, fieldnames=list(rows[0]))
    if header:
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
    """The shape checks as a table: PASS, FAIL or not judged (too few runs), name, detail."""
    verdict = {True: "PASS", False: "**FAIL**", None: NOT_JUDGED}
    return md_table(
        ["check", "result", "detail"],
        [[c["name"], verdict[c["passed"]], c["detail"]] for c in checks],
    )


def errors_md(errors: Sequence[dict[str, Any]]) -> str:
    """A paragraph on the ERROR rows (episodes that raised), or '' when there are none.

    They are excluded from every table and figure; the paragraph says how many, which ones and
    where their tracebacks are.
    """
    if not errors:
        return ""
    shown = ", ".join(f"`{e['key']}`" for e in errors[:10])
    more = f" and {len(errors) - 10} more" if len(errors) > 10 else ""
    return (
        f"**{len(errors)} episode(s) raised (ERROR rows)**: {shown}{more}. They are excluded "
        "from every figure above; their tracebacks are in `errors.log`, and "
        "`--resume --retry-errors` reruns them.\n"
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


def git_commit() -> str | None:
    """The commit of the checkout the package runs from, or None outside git."""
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
        "git_commit": git_commit(),
        "created_utc": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
    }


def figure(width: float, height: float, ncols: int = 1, nrows: int = 1):
    """A matplotlib Figure (no pyplot state) of ``width x height`` inches with ``nrows x ncols``
    axes; returns ``(fig, axes)`` (matplotlib's ``subplots`` shapes)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=110, layout="constrained")
    axes = fig.subplots(nrows, ncols)
    return fig, axes


SERVICE_OUTCOMES = ("success", "denial", "latency")


def service_bars(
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


def condition_row(name: str, c: dict[str, Any]) -> dict[str, Any]:
    """One CSV row of a condition: its figures, with the service counts, shares and their
    confidence intervals flattened into columns."""
    row = {"condition": name}
    row.update({k: v for k, v in c.items() if k not in ("service", "service_check")})
    for k in ("success", "denial", "latency"):
        row[f"service_{k}"] = c["service"][k]
        row[f"service_{k}_share"] = c["service_check"][k]["observed"]
        row[f"service_{k}_ci_low"] = c["service_check"][k]["ci_low"]
        row[f"service_{k}_ci_high"] = c["service_check"][k]["ci_high"]
    return row
