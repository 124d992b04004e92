"""Experiment C: the logistics stress test. Logistics planners against threat densities.

A fleet of manoeuvre units, tankers and depots drives one scenario (the config's ``episode``:
the shipped supply run plus a ``fleet`` and a ``[resupply]`` with ``model = "rendezvous"``).
Each condition is a (logistics planner, threat density) pair: ``density`` threats are drawn on
the map from their own streams (``xy = "sampled"``) with the config's radius and lethality.
Run ``i`` of every condition shares its episode seed (a paired design): the same starts, goals,
depots and threat places, so two planners differ only in what they decide.

Per condition it reports the unit completion (the share of manoeuvre units that arrive, mean
over runs), starvations, tankers lost, fuel delivered and the wait at the rendezvous, each
with a 95 % interval; and, per density, the paired difference in unit completion between each
planner and the first.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mjtestbed.errors import ConfigError
from mjtestbed.experiments.batch import run_supply_tasks
from mjtestbed.experiments.config import CTerrain, ExperimentCConfig, ThreatTemplate, deep_merge
from mjtestbed.experiments.episodes import AO_CLEARS, base_episode_dict, condition_tasks
from mjtestbed.experiments.runner import ERROR, Task, error_rows, is_error
from mjtestbed.experiments.stats import judged, mean_ci, paired_difference
from mjtestbed.paths import data_dir

SHARE = (0.0, 1.0)
LOST = ("IMMOBILIZED", "STARVED")
"""Tanker outcomes that count as a tanker lost (interdicted, stuck or run dry)."""


def condition_name(planner: str, density: int, terrain: str | None = None) -> str:
    """``covered-t4`` (``jacksboro-covered-t4`` on a ``terrain`` after the first): the key
    prefix of a condition."""
    return f"{terrain + '-' if terrain else ''}{planner}-t{density}"


def conditions(cfg: ExperimentCConfig) -> list[tuple[CTerrain, str, int, str]]:
    """``(terrain, planner, density, name)`` of every condition in task order: terrain by
    terrain, density by density, planner by planner."""
    return [
        (terrain, planner, density, condition_name(planner, density, terrain.name if k else None))
        for k, terrain in enumerate(cfg.terrains)
        for density in cfg.threat_densities
        for planner in cfg.planners
    ]


def terrain_episode(cfg: ExperimentCConfig, terrain: CTerrain) -> dict[str, Any]:
    """The episode config on ``terrain`` before planner and threats (validated, JSON-ready):
    the experiment's episode, the terrain's overrides and its AO.

    Raises:
        ConfigError: the DEM is not found, or the merged episode is invalid (named).
    """
    overrides = deep_merge(cfg.episode, terrain.episode)
    if terrain.file is not None:
        ao = {"file": dem_path(terrain), "bbox": terrain.bbox, "bbox_crs": terrain.bbox_crs}
        if terrain.resample_m is not None:
            ao["resample_m"] = terrain.resample_m
        overrides = deep_merge(overrides, {"terrain": {**AO_CLEARS, **ao}})
    try:
        return base_episode_dict(overrides)
    except ConfigError as exc:
        raise ConfigError(f"experiment c terrains.{terrain.name}: {exc}") from None


def dem_path(terrain: CTerrain) -> str:
    """The terrain's DEM file: its path as given, else the DEM of that name in terrain/.

    Raises:
        ConfigError: neither exists.
    """
    path = Path(str(terrain.file))
    if not path.is_file():
        path = data_dir("terrain") / str(terrain.file)
    if not path.is_file():
        raise ConfigError(
            f"experiment c terrains.{terrain.name}.file={terrain.file!r} is neither a file nor "
            "a DEM shipped in terrain/"
        )
    return str(path.resolve())


def c_episode(
    base: dict[str, Any], threat: ThreatTemplate, planner: str, density: int, physics: str,
    name: str | None = None,
) -> Any:  # fmt: skip
    """The episode config of a condition (validated; ``name`` for errors, by default the
    planner's and density's)."""
    from mjtestbed.kernel.config import parse_config

    template = threat.model_dump(mode="json")
    threats = [{"id": f"t{j + 1}", "xy": "sampled", **template} for j in range(density)]
    data = deep_merge(
        base,
        {"backend": physics, "resupply": {"planner": planner, "threats": threats}},
    )
    name = name or condition_name(planner, density)
    return parse_config(data, source=f"experiment c condition {name}")


def c_tasks(
    cfg: ExperimentCConfig, physics: str | None = None, sut_link: dict[str, Any] | None = None
) -> list[Task]:
    """Every episode task of Experiment C in :func:`conditions`' order (``sut_link``: an
    external SUT that drives the first unit and plans as ``external``)."""
    bases = {}
    for terrain in cfg.terrains:
        bases[terrain.name] = base = terrain_episode(cfg, terrain)
        model = base["resupply"]["model"]
        if model != "rendezvous":
            raise ConfigError(
                "experiment c: episode.resupply.model must be 'rendezvous' (tankers that "
                f"drive), got {model!r}"
            )
    tasks: list[Task] = []
    for branch, (terrain, planner, density, name) in enumerate(conditions(cfg)):
        threat = terrain.threat or cfg.threat
        ep = c_episode(
            bases[terrain.name], threat, planner, density, physics or cfg.physics, name
        ).model_dump(mode="json")
        runs = terrain.runs or cfg.runs
        new = condition_tasks(
            name, ep, runs, cfg.seed, paired=cfg.paired, branch=branch, sut_link=sut_link
        )
        for t in new:
            t.params.update(terrain=terrain.name, planner=planner, threats=density)
        tasks += new
    return tasks


def episode_figures(summary: dict[str, Any]) -> dict[str, Any]:
    """One episode's Experiment C figures from its summary (its ``vehicles`` and waits)."""
    units = [v for v in summary["vehicles"] if v["role"] != "tanker"]
    tankers = [v for v in summary["vehicles"] if v["role"] == "tanker"]
    return {
        "units": len(units),
        "units_completed": sum(v["outcome"] == "COMPLETED" for v in units),
        "units_starved": sum(v["outcome"] == "STARVED" for v in units),
        "units_interdicted": sum("interdicted" in (v["reason"] or "") for v in units),
        "units_stuck": sum(
            v["outcome"] == "IMMOBILIZED" and "interdicted" not in (v["reason"] or "")
            for v in units
        ),
        "units_timeout": sum(v["outcome"] == "TIMEOUT" for v in units),
        "tankers": len(tankers),
        "tankers_lost": sum(v["outcome"] in LOST for v in tankers),
        "fuel_delivered_pct": math.fsum(v["refill_total_pct"] for v in units),
        "waits_s": list(summary.get("rendezvous_waits_s") or ()),
        "denials": sum(v["service"]["denial"] for v in units),
        "outcome": summary["outcome"],  # the mission's (the fleet's rule)
        "ticks": summary["ticks"],
    }


def summarise_c(figures: Sequence[dict[str, Any]], errors: int) -> dict[str, Any]:
    """A condition's figures over its runs (ERROR rows excluded, counted in ``errors``)."""
    units = sum(f["units"] for f in figures)
    tankers = sum(f["tankers"] for f in figures)
    return {
        "runs": len(figures),
        "errors": errors,
        "unit_completion": mean_ci(
            [f["units_completed"] / f["units"] for f in figures], bounds=SHARE
        ),
        "units": units,
        "units_completed": sum(f["units_completed"] for f in figures),
        "starvations": sum(f["units_starved"] for f in figures),
        "units_interdicted": sum(f["units_interdicted"] for f in figures),
        "units_stuck": sum(f["units_stuck"] for f in figures),
        "units_timeout": sum(f["units_timeout"] for f in figures),
        "tankers": tankers,
        "tankers_lost": sum(f["tankers_lost"] for f in figures),
        "tanker_loss": mean_ci(
            [f["tankers_lost"] / f["tankers"] for f in figures if f["tankers"]], bounds=SHARE
        ),
        "fuel_delivered_pct": mean_ci([f["fuel_delivered_pct"] for f in figures]),
        "wait_s": mean_ci([w for f in figures for w in f["waits_s"]]),
        "denials": sum(f["denials"] for f in figures),
        "missions_completed": sum(f["outcome"] == "COMPLETED" for f in figures),
    }


def run_c(
    cfg: ExperimentCConfig,
    *,
    physics: str | None = None,
    out_dir: Path | None = None,
    resume: bool = False,
    workers: int | None = None,
    backend: str = "local",
    ray_address: str | None = None,
    progress: bool = True,
    limit: int | None = None,
    retry_errors: bool = False,
    sut_link: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Run Experiment C and return its results (the ``--json`` object).

    Args:
        cfg: the experiment config.
        physics: override of ``cfg.physics`` (``mujoco`` or ``kinematic``).
        sut_link: an external SUT (a :class:`~mjtestbed.sut.remote.SutLink` dict): it drives
            the first unit in every condition, and plans the logistics in ``external``'s.
        out_dir, resume, workers, backend, ray_address, progress, limit, retry_errors: see
            :func:`mjtestbed.experiments.runner.run_tasks`.
    """
    physics = physics or cfg.physics
    if physics == "warp":
        raise ConfigError(
            "experiment c runs fleets, which a MuJoCo Warp batch does not: use --physics "
            "mujoco or kinematic"
        )
    if "external" in cfg.planners and sut_link is None:
        raise ConfigError(
            "experiment c: planners includes 'external' (a lockstep SUT plans the logistics): "
            "give --sut-cmd or --sut-endpoint"
        )
    tasks = c_tasks(cfg, physics, sut_link)
    results = run_supply_tasks(
        tasks,
        physics,
        description="C: logistics stress",
        out_dir=out_dir,
        resume=resume,
        workers=workers,
        backend=backend,
        ray_address=ray_address,
        progress=progress,
        limit=limit,
        retry_errors=retry_errors,
    )
    per_task = _figures_of(results)
    figs: dict[str, dict[int, dict[str, Any]]] = {}
    errors: dict[str, int] = {}
    for t, r, f in zip(tasks, results, per_task, strict=True):
        name = t.params["condition"]
        figs.setdefault(name, {})
        errors[name] = errors.get(name, 0) + (r is not None and is_error(r))
        if f is not None:
            figs[name][t.params["run"]] = f
    rows = []
    for terrain, planner, density, name in conditions(cfg):
        row = summarise_c(list(figs[name].values()), errors[name])
        rows.append(
            {"name": name, "terrain": terrain.name, "planner": planner, "threats": density, **row}
        )
    out: dict[str, Any] = {
        "experiment": "c",
        "seed": cfg.seed,
        "physics": physics,
        "runs": cfg.runs,
        "paired": cfg.paired,
        "planners": list(cfg.planners),
        "threat_densities": list(cfg.threat_densities),
        "threat": cfg.threat.model_dump(mode="json"),
        "terrains": [_terrain_public(cfg, t) for t in cfg.terrains],
        "conditions": rows,
        "comparisons": _comparisons(cfg, figs),
        "errors": error_rows(tasks, results),
        "episode_base": base_episode_dict(cfg.episode),
    }
    out["checks"] = checks_c(cfg, out)
    out["_episodes"] = _rows(tasks, results, per_task)
    return out


def _terrain_public(cfg: ExperimentCConfig, terrain: CTerrain) -> dict[str, Any]:
    """A terrain of the results: its config, with the runs and threat it takes, and an AO's
    size and grid (``ao``, from the file's metadata)."""
    out = {
        **terrain.model_dump(mode="json"),
        "runs": terrain.runs or cfg.runs,
        "threat": (terrain.threat or cfg.threat).model_dump(mode="json"),
    }
    if terrain.file is not None:
        from mjtestbed.terrain.ao import area_manifest

        ao = area_manifest(
            dem_path(terrain),
            bbox=terrain.bbox,
            bbox_crs=terrain.bbox_crs,
            resample_m=terrain.resample_m,
        )
        out["ao"] = {**ao, "file": terrain.file}  # as given: no path of this machine
    return out


def _comparisons(
    cfg: ExperimentCConfig, figs: dict[str, dict[int, dict[str, Any]]]
) -> list[dict[str, Any]]:
    """Per terrain and density, each later planner's paired difference in unit completion
    from the first planner's."""

    def completion(name: str) -> dict[int, float]:
        return {i: f["units_completed"] / f["units"] for i, f in figs[name].items()}

    names = {(t.name, planner, density): name for t, planner, density, name in conditions(cfg)}
    first = cfg.planners[0]
    out = []
    for terrain in cfg.terrains:
        for density in cfg.threat_densities:
            base = completion(names[terrain.name, first, density])
            for planner in cfg.planners[1:]:
                other = completion(names[terrain.name, planner, density])
                out.append(
                    {
                        "terrain": terrain.name,
                        "threats": density,
                        "planner": planner,
                        "against": first,
                        "unit_completion_difference": paired_difference(base, other),
                    }
                )
    return out


def checks_c(cfg: ExperimentCConfig, res: dict[str, Any]) -> list[dict[str, Any]]:
    """The issue's goal as a check, per terrain: at the highest threat density, each later
    planner's unit completion exceeds the first's by a paired 95 % interval that excludes 0."""
    top = max(cfg.threat_densities)
    checks = []
    for comp in res["comparisons"]:
        if comp["threats"] != top:
            continue
        d = comp["unit_completion_difference"]
        passed = bool(d["excludes_zero"] and d["mean"] > 0)
        detail = (
            f"{d['n']} paired runs: {d['mean']:+.3f} [{d['ci_low']:+.3f}, {d['ci_high']:+.3f}]"
            if d["ci_low"] is not None
            else f"{d['n']} paired runs: too few for an interval"
        )
        check = {
            "name": f"{comp['terrain']}: {comp['planner']}'s unit completion exceeds "
            f"{comp['against']}'s at {top} threats (paired 95% CI of the difference above 0)",
            "passed": passed,
            "detail": detail,
        }
        checks.append(judged(check, d["n"]))
    return checks


def _figures_of(results: Sequence[dict[str, Any] | None]) -> list[dict[str, Any] | None]:
    """:func:`episode_figures` of each result (None for a task not run or an ERROR row)."""
    return [None if r is None or is_error(r) else episode_figures(r) for r in results]


def episode_rows_c(
    tasks: Sequence[Task], results: Sequence[dict[str, Any] | None]
) -> list[dict[str, Any]]:
    """One flat row per episode (CSV); an ERROR row has outcome ``ERROR`` and no figures."""
    return _rows(tasks, results, _figures_of(results))


def _rows(
    tasks: Sequence[Task],
    results: Sequence[dict[str, Any] | None],
    figures: Sequence[dict[str, Any] | None],
) -> list[dict[str, Any]]:
    rows = []
    for t, r, f in zip(tasks, results, figures, strict=True):
        if r is None:
            continue
        row = {
            "terrain": t.params["terrain"],
            "condition": t.params["condition"],
            "planner": t.params["planner"],
            "threats": t.params["threats"],
            "run": t.params["run"],
            "seed": t.seed,
            "physics": t.params["episode"]["backend"],
        }
        if f is None:  # an ERROR row
            rows.append({**row, "outcome": ERROR})
            continue
        waits = f["waits_s"]
        rows.append(
            {
                **row,
                **{k: v for k, v in f.items() if k != "waits_s"},
                "rendezvous": len(waits),
                "mean_wait_s": float(np.mean(waits)) if waits else None,
            }
        )
    return rows
