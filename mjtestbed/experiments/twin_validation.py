"""Twin validation: the kinematic backend against MuJoCo on paired seeds (issue 14).

For every run ``i`` (episode seed ``task_seed(S, i)``: with ``S = 2026`` these are Experiment
B's seeds), every condition (permissive 0 %, contested 40 % interdiction) and every planner, the
same supply-run episode is run once in MuJoCo (the reference) and once in the kinematic twin.
The pairs are compared on:

* **outcome agreement** and its confusion matrix (rows MuJoCo, columns the twin);
* **ticks to arrival** where both complete: relative error ``(twin − MuJoCo) / MuJoCo``,
  median and p90 of its magnitude;
* **fuel on arrival** where both complete: mean absolute difference, percentage points;
* **path deviation**: distance of each twin path point from the MuJoCo path (a polyline),
  mean and max per pair.

Tasks go through :func:`mjtestbed.experiments.runner.run_tasks` (local pool or Ray, saved as
they finish, ``resume``), so the result does not depend on the worker count.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mjtestbed.errors import ConfigError, PhysicsError
from mjtestbed.experiments.runner import Task, error_rows, is_error, run_tasks, task_seed

PLANNERS = ("greedy", "risk_aware")
"""The built-in planners that plan on the classes."""
CONDITIONS = {"permissive": 0.0, "contested": 0.4}
"""Condition name -> interdiction rate (Experiment B's)."""
BACKENDS = ("mujoco", "kinematic")
DEFAULT_SEED = 2026
"""Experiment B's root seed: ``validate twin --runs 100`` pairs Experiment B's 200 episodes."""
CALIBRATION_SEED = 2028
"""Root seed of the episodes the twin was calibrated on (never an evaluation seed)."""
PATH_EVERY_TICKS = 5
"""The lead's position is kept every this many ticks (path deviation)."""
JSON_KEYS = (
    "runs",
    "outcome_agreement",
    "ticks_rel_err_median",
    "ticks_rel_err_p90",
    "fuel_abs_err_pp",
    "confusion",
)
"""What ``validate twin --json`` prints."""


def twin_tasks(
    config: dict[str, Any],
    runs: int,
    seed: int = DEFAULT_SEED,
    planners: Sequence[str] = PLANNERS,
    conditions: Sequence[str] = tuple(CONDITIONS),
) -> list[Task]:
    """One task per (planner, condition, backend, run); run ``i`` has seed ``task_seed(seed, i)``.

    Raises:
        ConfigError: a bad run count, planner or condition.
    """
    from mjtestbed.kernel.config import parse_config

    if runs < 1:
        raise ConfigError(f"runs={runs} must be >= 1")
    for p in planners:
        if p not in PLANNERS:
            raise ConfigError(f"planner {p!r} is not one of {', '.join(PLANNERS)}")
    for c in conditions:
        if c not in CONDITIONS:
            raise ConfigError(f"condition {c!r} is not one of {', '.join(CONDITIONS)}")
    tasks = []
    for planner in planners:
        for cond in conditions:
            for backend in BACKENDS:
                ep = parse_config(
                    {
                        **config,
                        "sut": planner,
                        "backend": backend,
                        "logistics": {
                            **config.get("logistics", {}),
                            "interdiction_rate": CONDITIONS[cond],
                        },
                    },
                    source="twin validation",
                ).model_dump(mode="json")
                tasks += [
                    Task(
                        key=f"twin/{planner}/{cond}/{backend}/{i:04d}",
                        params={
                            "episode": ep,
                            "planner": planner,
                            "condition": cond,
                            "backend": backend,
                            "run": i,
                        },
                        seed=task_seed(seed, i),
                    )
                    for i in range(runs)
                ]
    return tasks


def twin_episode(params: dict[str, Any], seed: int) -> dict[str, Any]:
    """Task: one supply-run episode; its summary and the lead's path.

    Returns:
        The episode summary dict plus ``planner``, ``condition``, ``backend``, ``run`` and
        ``path`` (``[[x, y], ...]`` every :data:`PATH_EVERY_TICKS` ticks, the last tick too);
        ``outcome`` is ``"SPAWN_REFUSED"`` when the physics refuses the start.
    """
    from mjtestbed.kernel import run_episode
    from mjtestbed.kernel.config import parse_config

    path: list[list[float]] = []
    last: list[Any] = [None]

    def on_tick(rec: Any) -> None:
        p = rec.states[rec.lead_id].position_m
        last[0] = [round(float(p[0]), 2), round(float(p[1]), 2)]
        if rec.tick % PATH_EVERY_TICKS == 0:
            path.append(last[0])

    base = {k: params[k] for k in ("planner", "condition", "backend", "run")}
    try:
        summary = run_episode(parse_config(params["episode"], source="task"), seed, on_tick=on_tick)
    except PhysicsError as exc:
        return {**base, "seed": seed, "outcome": "SPAWN_REFUSED", "error": str(exc), "path": []}
    if last[0] is not None and (not path or path[-1] != last[0]):
        path.append(last[0])
    out = summary.to_dict()
    out.update(base)
    out["path"] = path
    return out


def _point_to_polyline(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    """Distance of each point ``(n, 2)`` from the polyline ``(m, 2)``."""
    if len(line) == 0 or len(points) == 0:
        return np.zeros(0)
    if len(line) == 1:
        return np.linalg.norm(points - line[0], axis=1)
    a, b = line[:-1], line[1:]
    ab = b - a
    den = np.maximum((ab * ab).sum(axis=1), 1e-12)
    out = np.empty(len(points))
    for k, p in enumerate(points):
        t = np.clip(((p - a) * ab).sum(axis=1) / den, 0.0, 1.0)
        d = a + t[:, None] * ab - p
        out[k] = float(np.sqrt((d * d).sum(axis=1).min()))
    return out


def path_deviation(twin: Sequence[Sequence[float]], ref: Sequence[Sequence[float]]) -> dict:
    """``{"mean_m", "max_m"}``: distance of the twin's path points from the reference path."""
    d = _point_to_polyline(np.asarray(twin, np.float64), np.asarray(ref, np.float64))
    if d.size == 0:
        return {"mean_m": None, "max_m": None}
    return {"mean_m": round(float(d.mean()), 3), "max_m": round(float(d.max()), 3)}


def pair_rows(results: Sequence[dict[str, Any] | None]) -> list[dict[str, Any]]:
    """One row per (planner, condition, run) with both backends' figures side by side; a pair
    with an ERROR row (an episode that raised) has no row."""
    by: dict[tuple, dict[str, dict]] = {}
    for r in results:
        if r is None or is_error(r):
            continue
        by.setdefault((r["planner"], r["condition"], r["run"]), {})[r["backend"]] = r
    rows = []
    for (planner, cond, run), pair in sorted(by.items()):
        m, k = pair.get("mujoco"), pair.get("kinematic")
        if m is None or k is None:
            continue
        row: dict[str, Any] = {
            "planner": planner,
            "condition": cond,
            "run": run,
            "seed": m.get("seed"),
            "outcome_mujoco": m["outcome"],
            "outcome_twin": k["outcome"],
            "ticks_mujoco": m.get("ticks"),
            "ticks_twin": k.get("ticks"),
            "fuel_mujoco": m.get("fuel_on_arrival_pct"),
            "fuel_twin": k.get("fuel_on_arrival_pct"),
            "distance_mujoco": m.get("distance_m"),
            "distance_twin": k.get("distance_m"),
            "ticks_rel_err": None,
            "fuel_err_pp": None,
        }
        if m["outcome"] == k["outcome"] == "COMPLETED":
            row["ticks_rel_err"] = (k["ticks"] - m["ticks"]) / m["ticks"]
            row["fuel_err_pp"] = float(k["fuel_on_arrival_pct"]) - float(m["fuel_on_arrival_pct"])
        dev = path_deviation(k.get("path", []), m.get("path", []))
        row["path_dev_mean_m"] = dev["mean_m"]
        row["path_dev_max_m"] = dev["max_m"]
        rows.append(row)
    return rows


def _stats(rows: list[dict[str, Any]]) -> dict[str, Any]:
    n = len(rows)
    agree = sum(1 for r in rows if r["outcome_mujoco"] == r["outcome_twin"])
    conf: dict[str, dict[str, int]] = {}
    for r in rows:
        row = conf.setdefault(r["outcome_mujoco"], {})
        row[r["outcome_twin"]] = row.get(r["outcome_twin"], 0) + 1
    conf = {a: dict(sorted(b.items())) for a, b in sorted(conf.items())}
    rel = np.array([r["ticks_rel_err"] for r in rows if r["ticks_rel_err"] is not None])
    fuel = np.array([r["fuel_err_pp"] for r in rows if r["fuel_err_pp"] is not None])
    dev = np.array([r["path_dev_mean_m"] for r in rows if r["path_dev_mean_m"] is not None])
    dmax = np.array([r["path_dev_max_m"] for r in rows if r["path_dev_max_m"] is not None])

    def q(a: np.ndarray, p: float) -> float | None:
        return round(float(np.quantile(a, p)), 5) if a.size else None

    return {
        "runs": n,
        "agree": agree,
        "outcome_agreement": round(agree / n, 5) if n else None,
        "confusion": conf,
        "both_completed": int(rel.size),
        "ticks_rel_err_median": q(np.abs(rel), 0.5),
        "ticks_rel_err_p90": q(np.abs(rel), 0.9),
        "ticks_rel_err_signed_median": q(rel, 0.5),
        "fuel_abs_err_pp": round(float(np.mean(np.abs(fuel))), 4) if fuel.size else None,
        "fuel_err_pp_mean": round(float(np.mean(fuel)), 4) if fuel.size else None,
        "fuel_abs_err_pp_median": q(np.abs(fuel), 0.5),
        "fuel_abs_err_pp_p90": q(np.abs(fuel), 0.9),
        "path_dev_mean_m_median": q(dev, 0.5),
        "path_dev_max_m_p90": q(dmax, 0.9),
    }


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Pooled figures of all pairs plus one block per planner/condition (``by_group``)."""
    out = _stats(rows)
    groups: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(f"{r['planner']}/{r['condition']}", []).append(r)
    out["by_group"] = {g: _stats(v) for g, v in sorted(groups.items())}
    return out


def run_twin_validation(
    config: dict[str, Any],
    *,
    runs: int,
    seed: int = DEFAULT_SEED,
    planners: Sequence[str] = PLANNERS,
    conditions: Sequence[str] = tuple(CONDITIONS),
    out_dir: Path | None = None,
    resume: bool = False,
    workers: int | None = None,
    backend: str = "local",
    ray_address: str | None = None,
    progress: bool = True,
    retry_errors: bool = False,
) -> dict[str, Any]:
    """Run the paired episodes and return :func:`summarise`'s dict plus ``seed``, ``planners``,
    ``conditions``, ``pairs`` (the rows of :func:`pair_rows`) and ``errors`` (the ERROR rows,
    whose pairs are left out)."""
    tasks = twin_tasks(config, runs, seed, planners, conditions)
    results = run_tasks(
        twin_episode,
        tasks,
        out_dir=out_dir,
        resume=resume,
        workers=workers,
        backend=backend,
        ray_address=ray_address,
        progress=progress,
        description="twin validation",
        retry_errors=retry_errors,
    )
    rows = pair_rows(results)
    out = summarise(rows)
    out.update(
        {
            "seed": seed,
            "runs_per_group": runs,
            "planners": list(planners),
            "conditions": list(conditions),
            "pairs": rows,
            "errors": error_rows(tasks, results),
        }
    )
    return out


# ------------------------------------------------------------------------------------ report
def report_md(res: dict[str, Any], *, command: str = "", calibration: str = "") -> str:
    """The Markdown report of a twin validation."""

    def f(v: Any, fmt: str = "{:.1%}") -> str:
        return "n/a" if v is None else fmt.format(v)

    lines = [
        "# Twin validation: the kinematic backend against MuJoCo on paired seeds\n",
        f"- command: `{command}`" if command else "",
        f"- root seed {res['seed']} (episode seed of run i: task_seed({res['seed']}, i)); "
        f"{res['runs_per_group']} runs x planners {', '.join(res['planners'])} x conditions "
        f"{', '.join(res['conditions'])}",
        f"- calibration: {calibration}" if calibration else "",
        f"- pairs: {res['runs']}; both completed: {res['both_completed']}"
        + (
            f"; **{len(res['errors'])} episode(s) raised (ERROR rows, tracebacks in "
            "errors.log): their pairs are left out**"
            if res.get("errors")
            else ""
        )
        + "\n",
        "| figure | value | goal |",
        "|---|---|---|",
        f"| outcome agreement | **{f(res['outcome_agreement'])}** ({res['agree']} of "
        f"{res['runs']}) | ≥ 98 % |",
        f"| median \\|ticks error\\| (both completed) | **{f(res['ticks_rel_err_median'])}** "
        f"(signed {f(res['ticks_rel_err_signed_median'], '{:+.1%}')}) | ≤ 5 % |",
        f"| p90 \\|ticks error\\| | {f(res['ticks_rel_err_p90'])} | |",
        f"| fuel on arrival, mean \\|error\\| | **{f(res['fuel_abs_err_pp'], '{:.2f}')} pp** "
        f"(mean signed {f(res['fuel_err_pp_mean'], '{:+.2f}')}, median "
        f"{f(res['fuel_abs_err_pp_median'], '{:.2f}')}, p90 "
        f"{f(res['fuel_abs_err_pp_p90'], '{:.2f}')}) | ≤ 3 pp |",
        f"| path deviation: median of the mean per pair | "
        f"{f(res['path_dev_mean_m_median'], '{:.2f} m')} | |",
        f"| path deviation: p90 of the max per pair | {f(res['path_dev_max_m_p90'], '{:.2f} m')} "
        "| |",
        "",
        "Confusion matrix (rows MuJoCo, columns the twin):\n",
    ]
    outs = sorted({o for row in res["confusion"].values() for o in row} | set(res["confusion"]))
    lines.append("| MuJoCo \\ twin | " + " | ".join(outs) + " |")
    lines.append("|---|" + "---|" * len(outs))
    for a in outs:
        row = res["confusion"].get(a, {})
        lines.append(f"| {a} | " + " | ".join(str(row.get(b, 0)) for b in outs) + " |")
    lines += [
        "",
        "By planner and condition:\n",
        "| group | pairs | agreement | median \\|ticks err\\| | p90 | fuel \\|err\\| pp | "
        "path dev (median mean) |",
        "|---|---|---|---|---|---|---|",
    ]
    for g, s in res["by_group"].items():
        lines.append(
            f"| {g} | {s['runs']} | {f(s['outcome_agreement'])} | "
            f"{f(s['ticks_rel_err_median'])} | {f(s['ticks_rel_err_p90'])} | "
            f"{f(s['fuel_abs_err_pp'], '{:.2f}')} | {f(s['path_dev_mean_m_median'], '{:.2f} m')} |"
        )
    dis = [p for p in res["pairs"] if p["outcome_mujoco"] != p["outcome_twin"]]
    if dis:
        lines += ["", "Disagreements:\n", "| planner | condition | run | MuJoCo | twin |"]
        lines.append("|---|---|---|---|---|")
        for p in dis:
            lines.append(
                f"| {p['planner']} | {p['condition']} | {p['run']} | {p['outcome_mujoco']} "
                f"({p['ticks_mujoco']} ticks) | {p['outcome_twin']} ({p['ticks_twin']} ticks) |"
            )
    lines += ["", "![twin validation](fig_twin.png)", ""]
    return "\n".join(x for x in lines if x is not None) + "\n"


def figures(res: dict[str, Any], out_dir: Path) -> list[Path]:
    """``fig_twin.png``: confusion matrix, ticks, fuel on arrival and path deviation."""
    from matplotlib.figure import Figure

    pairs = res["pairs"]
    fig = Figure(figsize=(16, 4.2), dpi=110, layout="constrained")
    ax = fig.subplots(1, 4)
    outs = sorted({o for row in res["confusion"].values() for o in row} | set(res["confusion"]))
    mat = np.array([[res["confusion"].get(a, {}).get(b, 0) for b in outs] for a in outs])
    ax[0].imshow(mat, cmap="Blues")
    for i in range(len(outs)):
        for j in range(len(outs)):
            ax[0].text(j, i, str(mat[i, j]), ha="center", va="center")
    ax[0].set_xticks(range(len(outs)), outs, rotation=30, fontsize=7)
    ax[0].set_yticks(range(len(outs)), outs, fontsize=7)
    ax[0].set_xlabel("twin")
    ax[0].set_ylabel("MuJoCo")
    ax[0].set_title(f"outcome agreement {res['outcome_agreement']:.1%}")
    both = [p for p in pairs if p["ticks_rel_err"] is not None]
    tm = np.array([p["ticks_mujoco"] for p in both], float)
    tk = np.array([p["ticks_twin"] for p in both], float)
    if both:
        hi = float(max(tm.max(), tk.max())) * 1.05
        ax[1].plot([0, hi], [0, hi], "k--", lw=0.8)
        ax[1].plot([0, hi], [0, 1.05 * hi], ":", color="grey", lw=0.8)
        ax[1].plot([0, hi], [0, 0.95 * hi], ":", color="grey", lw=0.8)
        ax[1].scatter(tm, tk, s=8)
    med = res["ticks_rel_err_median"]
    ax[1].set_title(f"ticks to arrival (median |err| {med:.1%})" if med is not None else "ticks")
    ax[1].set_xlabel("MuJoCo ticks")
    ax[1].set_ylabel("twin ticks")
    fm = np.array([p["fuel_mujoco"] for p in both], float)
    fk = np.array([p["fuel_twin"] for p in both], float)
    ax[2].plot([0, 100], [0, 100], "k--", lw=0.8)
    if both:
        ax[2].scatter(fm, fk, s=8)
    fa = res["fuel_abs_err_pp"]
    ax[2].set_title(f"fuel on arrival (mean |err| {fa:.2f} pp)" if fa is not None else "fuel")
    ax[2].set_xlabel("MuJoCo %")
    ax[2].set_ylabel("twin %")
    dev = [p["path_dev_mean_m"] for p in pairs if p["path_dev_mean_m"] is not None]
    dmx = [p["path_dev_max_m"] for p in pairs if p["path_dev_max_m"] is not None]
    if dev:
        bins = np.linspace(0, max(max(dmx), 1.0), 30)
        ax[3].hist(dev, bins=bins, alpha=0.7, label="mean per pair")
        ax[3].hist(dmx, bins=bins, alpha=0.5, label="max per pair")
        ax[3].legend(fontsize=7)
    ax[3].set_title("path deviation from MuJoCo")
    ax[3].set_xlabel("m")
    ax[3].set_ylabel("pairs")
    path = out_dir / "fig_twin.png"
    fig.savefig(path)
    return [path]


PAIR_FIELDS = (
    "planner",
    "condition",
    "run",
    "seed",
    "outcome_mujoco",
    "outcome_twin",
    "ticks_mujoco",
    "ticks_twin",
    "ticks_rel_err",
    "fuel_mujoco",
    "fuel_twin",
    "fuel_err_pp",
    "distance_mujoco",
    "distance_twin",
    "path_dev_mean_m",
    "path_dev_max_m",
)
"""Columns of ``pairs.csv``."""


def json_summary(res: dict[str, Any]) -> dict[str, Any]:
    """Exactly the ``--json`` keys (:data:`JSON_KEYS`)."""
    return {k: res[k] for k in JSON_KEYS}
