"""Experiment A (paper 6.3, 7.1): initialization validity of random vs terrain-aware spawns.

A spawn is a *validity failure* when it lands on a NO_GO cell (θ > θ_max, or nodata). Beyond the
paper, a subset of both spawn sets is placed in MuJoCo: the vehicle settles, holds a zero
command (does it slide?) and then drives uphill (does it move?). That proves the slope classifier
against physics instead of against itself.
"""

from __future__ import annotations

import functools
import itertools
from pathlib import Path
from typing import Any

import numpy as np

from mjtestbed.enums import TerrainClass
from mjtestbed.experiments.config import ExperimentAConfig, TerrainSpec
from mjtestbed.experiments.runner import Task, error_rows, is_error, run_tasks, task_seed
from mjtestbed.experiments.stats import binomial_check, judged, share
from mjtestbed.terrain.analysis import TerrainAnalysis
from mjtestbed.terrain.ao import area_manifest
from mjtestbed.terrain.heightmap import Heightmap
from mjtestbed.terrain.mobility import MobilityConfig, mobility_analysis

PAPER_A = {
    "random_failure_rate": 0.718,
    "terrain_aware_failure_rate": 0.0,
    "traversable_fraction": 0.276,
    "random_failure_rate_45": 0.258,
}
"""The paper's Table 1 and section 7.1 figures."""

_METHODS = ("random", "terrain_aware")
_PROBED = (*_METHODS, "terrain_aware_clearance")
# Seed tree of Experiment A: (0,) random spawns, (1, j) terrain-aware spawns at θ_max number j.
_RANDOM, _AWARE = 0, 1


@functools.lru_cache(maxsize=4)
def terrain(preset: str, seed: int, size: int | None) -> Heightmap:
    """The experiment's heightmap, generated once per process (it costs ~0.5 s at 1000²)."""
    from mjtestbed.terrain.presets import generate_preset

    return generate_preset(preset, seed=seed, size=size)


@functools.lru_cache(maxsize=4)
def _area(file: str, bbox, bbox_crs: str, resample_m: float | None) -> Heightmap:
    from mjtestbed.terrain.ao import read_area

    return read_area(file, bbox=bbox, bbox_crs=bbox_crs, resample_m=resample_m)  # type: ignore[arg-type]


def heightmap_of(spec: TerrainSpec) -> Heightmap:
    """The heightmap a :class:`TerrainSpec` names: its AO from a DEM, else its preset (cached)."""
    if spec.file is not None:
        return _area(spec.file, spec.bbox, spec.bbox_crs, spec.resample_m)
    return terrain(spec.preset, spec.seed, spec.size)


def ao_of(spec: TerrainSpec) -> dict[str, Any]:
    """The AO record of a spec with a DEM file: name, bbox, CRS (see ``area_manifest``)."""
    assert spec.file is not None
    return area_manifest(
        spec.file, bbox=spec.bbox, bbox_crs=spec.bbox_crs, resample_m=spec.resample_m
    )


@functools.lru_cache(maxsize=8)
def _analysis(
    spec: TerrainSpec,
    method: str,
    slope_max: float,
    key_pct: float,
    mobility: MobilityConfig,
) -> TerrainAnalysis:
    return mobility_analysis(
        heightmap_of(spec),
        slope_max_deg=slope_max,
        key_percentile=key_pct,
        mobility=mobility,
        method=method,
    )


def analysis_of(
    spec: TerrainSpec,
    slope_max_deg: float,
    key_percentile: float,
    mobility: MobilityConfig | None = None,
) -> TerrainAnalysis:
    """The analysis of a spec's map at the given thresholds (cached per process).

    ``mobility`` picks the classifier (default: footprint-aware; ``point`` is the paper's).
    """
    return _analysis(
        spec,
        spec.method,
        float(slope_max_deg),
        float(key_percentile),
        mobility or MobilityConfig(),
    )


def _validity(an: TerrainAnalysis, x: np.ndarray, y: np.ndarray) -> dict[str, Any]:
    invalid = int(np.count_nonzero(an.class_at(x, y) == np.uint8(TerrainClass.NO_GO)))
    n = int(x.size)
    return {"n": n, "invalid": invalid, "failure_rate": invalid / n if n else 0.0}


def _points(x: np.ndarray, y: np.ndarray, an: TerrainAnalysis) -> dict[str, list]:
    return {
        "x_m": [round(float(v), 3) for v in x],
        "y_m": [round(float(v), 3) for v in y],
        "slope_deg": [round(float(v), 3) for v in an.slope_at(x, y)],
        "cls": [int(v) for v in an.class_at(x, y)],
    }


def sample_spawns(cfg: ExperimentAConfig) -> dict[str, Any]:
    """Draw both spawn sets and judge them at every θ_max (no physics).

    The same uniform-random points are judged at each θ_max (a paired comparison); the
    terrain-aware sampler draws afresh from the admissible set of each θ_max.

    Returns:
        ``{"levels": [{slope_max_deg, random, terrain_aware, traversable_fraction,
        binomial}...], "points": {"random": {...}, "terrain_aware": {...}}}``; points hold the
        primary θ_max spawns (x_m, y_m, slope_deg, cls).
    """
    from mjtestbed.terrain.sampling import TerrainSampler, uniform_random

    hm = heightmap_of(cfg.terrain)
    classes = tuple(TerrainClass[c] for c in cfg.classes)
    an0 = analysis_of(cfg.terrain, cfg.slope_max_deg, cfg.key_percentile, cfg.mobility)
    rnd = uniform_random(
        hm, cfg.runs, np.random.default_rng(task_seed(cfg.seed, _RANDOM)), analysis=an0
    )
    rx, ry = np.asarray(rnd.x_m, np.float64), np.asarray(rnd.y_m, np.float64)
    levels = []
    points: dict[str, Any] = {}
    for j, theta in enumerate((cfg.slope_max_deg, *cfg.extra_slope_max_deg)):
        an = analysis_of(cfg.terrain, theta, cfg.key_percentile, cfg.mobility)
        sampler = TerrainSampler(hm, an, clearance_m=cfg.clearance_m)
        aware = sampler.sample(
            cfg.runs, classes=classes, rng=np.random.default_rng(task_seed(cfg.seed, _AWARE, j))
        )
        ax, ay = np.asarray(aware.x_m, np.float64), np.asarray(aware.y_m, np.float64)
        r = _validity(an, rx, ry)
        no_go_share = 1.0 - an.c_free
        levels.append(
            {
                "slope_max_deg": float(theta),
                "random": r,
                "terrain_aware": _validity(an, ax, ay),
                "traversable_fraction": an.c_free,
                # Uniform random spawns fail as Binomial(n, NO_GO share): a check on the sampler.
                "random_vs_no_go_share": binomial_check(r["invalid"], r["n"], no_go_share),
            }
        )
        if j == 0:
            points = {"random": _points(rx, ry, an), "terrain_aware": _points(ax, ay, an)}
            if cfg.physics.clearance_m > 0 and cfg.physics.n > 0:
                # Beyond the paper: eq. 4 judges the point, the vehicle stands on a footprint.
                wide = TerrainSampler(hm, an, clearance_m=cfg.physics.clearance_m).sample(
                    cfg.physics.n * 2,
                    classes=classes,
                    rng=np.random.default_rng(task_seed(cfg.seed, _AWARE, 1000)),
                )
                points["terrain_aware_clearance"] = _points(
                    np.asarray(wide.x_m, np.float64), np.asarray(wide.y_m, np.float64), an
                )
    return {"levels": levels, "points": points}


# --------------------------------------------------------------------------------------------
# physics check (beyond the paper)
# --------------------------------------------------------------------------------------------
def physics_probe(params: dict[str, Any], seed: int) -> dict[str, Any]:
    """Task: spawn one vehicle in MuJoCo at ``params`` (x_m, y_m), hold, then drive uphill.

    Args:
        params: ``terrain`` (TerrainSpec fields), ``check`` (PhysicsCheckConfig fields),
            ``slope_max_deg``, ``x_m``, ``y_m``.
        seed: unused (the probe is deterministic); kept for the task signature.

    Returns:
        ``{"hold_drift_m", "climb_m", "slid", "immobilised", "tipped", "failed", ...}``.
    """
    from mjtestbed.experiments.config import PhysicsCheckConfig
    from mjtestbed.experiments.probe import probe_spawn

    spec = TerrainSpec(**params["terrain"])
    check = PhysicsCheckConfig(**params["check"])
    return probe_spawn(
        heightmap_of(spec),
        float(params["x_m"]),
        float(params["y_m"]),
        slope_max_deg=float(params["slope_max_deg"]),
        check=check,
    )


def physics_tasks(cfg: ExperimentAConfig, points: dict[str, Any]) -> list[Task]:
    """The MuJoCo probes: the first ``physics.n`` spawns of each set far enough from the edge."""
    hm = heightmap_of(cfg.terrain)
    x0, y0, x1, y1 = hm.extent_m
    margin = cfg.physics.patch_m / 2.0
    tasks = []
    for m, method in enumerate(_PROBED):
        if method not in points:
            continue
        pts = points[method]
        taken = 0
        for i, (x, y) in enumerate(zip(pts["x_m"], pts["y_m"], strict=True)):
            if taken >= cfg.physics.n:
                break
            if not (x0 + margin <= x <= x1 - margin and y0 + margin <= y <= y1 - margin):
                continue
            taken += 1
            tasks.append(
                Task(
                    key=f"physics/{method}/{i:05d}",
                    params={
                        "terrain": cfg.terrain.model_dump(mode="json"),
                        "check": cfg.physics.model_dump(mode="json"),
                        "slope_max_deg": cfg.slope_max_deg,
                        "method": method,
                        "x_m": x,
                        "y_m": y,
                        "slope_deg": pts["slope_deg"][i],
                        "cls": pts["cls"][i],
                    },
                    seed=task_seed(cfg.seed, 2, m, i),
                )
            )
    return tasks


def summarise_physics(tasks: list[Task], results: list[dict[str, Any]]) -> dict[str, Any]:
    """Counts per method, split by the classifier's verdict (NO_GO or traversable); ERROR rows
    (probes that raised) are left out and counted in ``errors``."""
    out: dict[str, Any] = {"backend": "mujoco"}
    no_go = int(TerrainClass.NO_GO)
    agree = total = 0
    for method in _PROBED:
        rows = [
            (t.params, r)
            for t, r in zip(tasks, results, strict=True)
            if t.params["method"] == method and r is not None and not is_error(r)
        ]
        n = len(rows)
        if method not in _METHODS and n == 0:
            continue
        block: dict[str, Any] = {"n": n}
        for flag in ("slid", "immobilised", "tipped", "failed"):
            block[flag] = sum(1 for _, r in rows if r[flag])
        block["failure_rate"] = share(block["failed"], n)
        on_no_go = [r for p, r in rows if p["cls"] == no_go]
        on_ok = [r for p, r in rows if p["cls"] != no_go]
        block["on_no_go"] = {"n": len(on_no_go), "failed": sum(r["failed"] for r in on_no_go)}
        block["on_traversable"] = {"n": len(on_ok), "failed": sum(r["failed"] for r in on_ok)}
        out[method] = block
        agree += sum(1 for p, r in rows if (p["cls"] == no_go) == bool(r["failed"]))
        total += n
    # Share of probes where the classifier's verdict (NO_GO) equals the physics verdict (failed).
    out["classifier_agreement"] = share(agree, total)
    out["errors"] = sum(1 for r in results if is_error(r))
    return out


def run_a(
    cfg: ExperimentAConfig,
    *,
    physics: str = "mujoco",
    out_dir: Path | None = None,
    resume: bool = False,
    workers: int | None = None,
    backend: str = "local",
    ray_address: str | None = None,
    progress: bool = True,
    retry_errors: bool = False,
) -> dict[str, Any]:
    """Run Experiment A and return its results (the ``--json`` object).

    Args:
        cfg: the experiment config.
        physics: ``mujoco`` runs the physics check; ``kinematic`` skips it (the kinematic
            backend treats NO_GO as impassable by definition, so it would only echo the
            classifier).
        out_dir, resume, workers, backend, ray_address, progress, retry_errors: see
            :func:`mjtestbed.experiments.runner.run_tasks`.
    """
    sampled = sample_spawns(cfg)
    main = sampled["levels"][0]
    result: dict[str, Any] = {
        "experiment": "a",
        "seed": cfg.seed,
        "terrain": cfg.terrain.model_dump(mode="json"),
        **({"ao": ao_of(cfg.terrain)} if cfg.terrain.file else {}),
        "slope_max_deg": cfg.slope_max_deg,
        "mobility": cfg.mobility.model_dump(mode="json"),
        "random": main["random"],
        "terrain_aware": main["terrain_aware"],
        "traversable_fraction": main["traversable_fraction"],
        "levels": sampled["levels"],
        "paper": PAPER_A,
    }
    if physics == "mujoco" and cfg.physics.n > 0:
        tasks = physics_tasks(cfg, sampled["points"])
        results = run_tasks(
            physics_probe,
            tasks,
            out_dir=out_dir,
            resume=resume,
            workers=workers,
            backend=backend,
            ray_address=ray_address,
            progress=progress,
            description="A: MuJoCo spawn probes",
            retry_errors=retry_errors,
        )
        result["physics"] = summarise_physics(tasks, results)
        result["physics"]["check"] = cfg.physics.model_dump(mode="json")
        probes = [
            {**{k: t.params[k] for k in ("method", "x_m", "y_m", "slope_deg", "cls")}, **r}
            for t, r in zip(tasks, results, strict=True)
            if r is not None and not is_error(r)
        ]
        result["errors"] = error_rows(tasks, results)
    else:
        result["physics"] = {
            "backend": physics,
            "skipped": True,
            "reason": "the physics check needs --physics mujoco and physics.n > 0",
        }
        probes = []
        result["errors"] = []
    result["checks"] = checks_a(result)
    result["_points"] = sampled["points"]
    result["_probes"] = probes
    return result


def checks_a(res: dict[str, Any]) -> list[dict[str, Any]]:
    """The shape checks of Experiment A, each ``{name, passed, detail}``."""
    checks = []
    for lvl in res["levels"]:
        ta = lvl["terrain_aware"]
        checks.append(
            {
                "name": f"terrain-aware violations are 0 at θ_max={lvl['slope_max_deg']:g}°",
                "passed": ta["invalid"] == 0,
                "detail": f"{ta['invalid']} of {ta['n']}",
            }
        )
        b = lvl["random_vs_no_go_share"]
        check = {
            "name": f"random failure share matches the NO_GO share at "
            f"θ_max={lvl['slope_max_deg']:g}° (binomial 95%)",
            "passed": b["inside"],
            "detail": f"{b['observed']:.3f} in [{b['ci_low']:.3f}, {b['ci_high']:.3f}], "
            f"expected {b['expected']:.3f}",
        }
        checks.append(judged(check, b["n"]))
    fr = [lvl["random"]["failure_rate"] for lvl in res["levels"]]
    th = [lvl["slope_max_deg"] for lvl in res["levels"]]
    order = np.argsort(th)
    ordered = [fr[i] for i in order]
    checks.append(
        {
            "name": "random failure rate falls as θ_max rises",
            "passed": all(a >= b for a, b in itertools.pairwise(ordered)),
            "detail": ", ".join(f"{th[i]:g}°: {fr[i]:.3f}" for i in order),
        }
    )
    phys = res.get("physics", {})
    if not phys.get("skipped"):
        ta = phys["terrain_aware"]
        checks.append(
            {
                "name": "terrain-aware spawns neither slide nor stall in MuJoCo",
                "passed": ta["failed"] == 0,
                "detail": f"{ta['failed']} of {ta['n']} failed "
                f"(slid {ta['slid']}, immobilised {ta['immobilised']}, tipped {ta['tipped']})",
            }
        )
        tc = phys.get("terrain_aware_clearance")
        if tc is not None:
            checks.append(
                {
                    "name": "terrain-aware spawns with footprint clearance neither slide nor "
                    "stall in MuJoCo",
                    "passed": tc["failed"] == 0,
                    "detail": f"{tc['failed']} of {tc['n']} failed (slid {tc['slid']}, "
                    f"immobilised {tc['immobilised']}, tipped {tc['tipped']})",
                }
            )
        rn = phys["random"]["on_no_go"]
        checks.append(
            {
                "name": "random spawns on NO_GO fail in MuJoCo (most of them)",
                "passed": rn["n"] == 0 or rn["failed"] >= 0.8 * rn["n"],
                "detail": f"{rn['failed']} of {rn['n']} failed",
            }
        )
    return checks
