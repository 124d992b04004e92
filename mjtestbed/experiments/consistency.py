"""The consistency audit: does the physics traverse what the classifier calls traversable?

A SUT that plans on the terrain classes and is then stopped by the physics on ground those
classes call traversable has met a defect of the testbed, not a planning error. The audit
measures how often that happens: for each seed it builds the supply-run scenario (terrain,
classes, start, goal), lets a built-in planner plan its route on the classes, and drives the
MuJoCo vehicle along it with the planners' pure-pursuit follower, logistics left out (no fuel,
no resupply, no events: mobility only). Every stop before the goal is a *testbed failure*,
recorded with its location, the class, point slope and footprint slope there, the heading
relative to the fall line, and its cause:

* ``rollover``: the hull tilted past the vehicle's tip-over angle;
* ``hull_contact``: the hull touched the ground in the stop window (high-centred, nosed in);
* ``side_slip``: over the stop window the hull moved more sideways than forward;
* ``traction``: the tracks spun without progress (the rest).

A stop is the vehicle's own immobilisation rule (the one that ends an episode IMMOBILIZED).

A draw whose terrain holds no admissible start/goal pair (the sampler's ``SamplingError``) is
not a failure of anything: it is recorded as a *skipped draw* with its reason, and the run draws
again from its own stream: draw ``k`` (1, 2, ...) of the run with seed ``s`` uses the episode
seed ``task_seed(s, k)``, at most :data:`REDRAWS` times. A run whose every draw is skipped ends
``skipped``. The summary counts the skipped draws and the skipped runs.
"""

from __future__ import annotations

import math
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np

from mjtestbed.enums import TerrainClass
from mjtestbed.errors import ConfigError, PhysicsError, SamplingError
from mjtestbed.experiments.runner import Task, error_rows, is_error, run_tasks, task_seed
from mjtestbed.terrain.analysis import TerrainAnalysis
from mjtestbed.terrain.heightmap import Heightmap

CAUSES = ("traction", "side_slip", "hull_contact", "rollover", "spawn")
"""Causes of a testbed failure: the four of :func:`stop_cause`, and ``spawn`` when the physics
refuses the start the sampler drew (the testbed cannot even place the vehicle)."""

PLANNERS = ("greedy", "risk_aware")
"""Built-in SUTs whose routes are planned on the classes (``direct`` ignores them)."""

DEFAULT_SEED = 2027
"""Root seed of the audit: held back from the experiments' 2026, never used to tune."""

_SEED_BRANCH = 20
"""Seed-tree branch of the audit's episode seeds (task_seed(seed, 20, i))."""

REDRAWS = 3
"""Draws a run may make after one with no admissible start/goal pair (seeds task_seed(s, k))."""

_WINDOW_S = 5.0
"""Seconds of history before a stop that its cause is read from."""


def heading_from_fall_line_deg(hm: Heightmap, x: float, y: float, heading_rad: float) -> float:
    """Hull heading relative to the local fall line, degrees in [0, 180]: 0 up, 90 across, 180
    down (0 on flat ground)."""
    from mjtestbed.experiments.probe import uphill_heading_rad

    up = uphill_heading_rad(hm, x, y)
    d = (heading_rad - up + math.pi) % (2.0 * math.pi) - math.pi
    return abs(math.degrees(d))


def stop_cause(history: list[Any]) -> str:
    """The cause of a stop from the telemetry of the window before it (oldest first)."""
    last = history[-1]
    if last.tipped_over:
        return "rollover"
    if any(t.hull_collision_count > 0 for t in history):
        return "hull_contact"
    first = history[0]
    d = np.subtract(last.position_m[:2], first.position_m[:2])
    h = 0.5 * (first.heading_rad + last.heading_rad)
    fwd = abs(float(d @ (math.cos(h), math.sin(h))))
    side = abs(float(d @ (-math.sin(h), math.cos(h))))
    if side > 1.0 and side > fwd:
        return "side_slip"
    return "traction"


def _point_info(analysis: TerrainAnalysis, x: float, y: float) -> dict[str, Any]:
    r, c = analysis._nearest_rc(x, y)
    fp = analysis.mobility_slope_deg[r, c]
    out = {
        "cls": TerrainClass(int(analysis.classes[r, c])).name,
        "slope_deg": round(float(analysis.slope_deg[r, c]), 3),
        "footprint_slope_deg": round(float(fp), 3),
    }
    if analysis.soil is not None:
        out["soil"] = soil_type_names(analysis, np.array([r]), np.array([c]))[0]
    return out


def soil_type_names(analysis: TerrainAnalysis, rows: np.ndarray, cols: np.ndarray) -> list[str]:
    """USCS type names of cells of a soil-aware analysis (``none`` on nodata)."""
    layer = analysis.soil.layer
    names = layer.table.name_by_code()
    return [names.get(int(t), "none") for t in layer.type_code[rows, cols]]


def drive_route(
    analysis: TerrainAnalysis,
    route: np.ndarray,
    *,
    vehicle=None,
    physics=None,
    max_speed_mps: float = 5.0,
    max_yaw_rate_rps: float = 0.8,
    goal_radius_m: float = 4.0,
    dt_s: float = 0.1,
    max_ticks: int = 1500,
    start_yaw_rad: float | None = None,
) -> dict[str, Any]:
    """Drive the MuJoCo vehicle along ``route`` with pure pursuit and report how it ended.

    On a soil-aware ``analysis`` the vehicle drives on its soil as in an episode (each tick,
    :func:`~mjtestbed.kernel.mujoco_backend.apply_soil_to_tracks`, the MuJoCo backend's), and
    a failure also names the USCS type under it (``soil``).

    Args:
        analysis: the classes the route was planned on (and its heightmap, the terrain).
        route: ``(n, 2)`` world (x, y) waypoints, start first.
        vehicle: :class:`mjtestbed.physics.VehicleConfig` (default: θ_max of ``analysis``).
        physics: :class:`mjtestbed.physics.PhysicsConfig`.
        max_speed_mps, max_yaw_rate_rps, goal_radius_m: the follower's limits.
        dt_s: control period, s (a multiple of the physics timestep).
        max_ticks: time limit in ticks.
        start_yaw_rad: initial heading (ENU, rad); None faces along the route's first metres.

    Returns:
        ``{"outcome": "completed" | "stopped" | "timeout", "ticks", "distance_m",
        "failure": None | {...}}``; a failure holds ``x_m``, ``y_m``, ``tick``, ``cause``,
        ``cls``, ``slope_deg``, ``footprint_slope_deg``, ``heading_from_fall_line_deg``,
        ``roll_deg``, ``pitch_deg``, ``slip``, ``route_progress``.
    """
    from mjtestbed.kernel.backends import SurfaceGrid, soil_traction
    from mjtestbed.kernel.mujoco_backend import apply_soil_to_tracks
    from mjtestbed.physics import PhysicsConfig, PhysicsWorld, Spawn, VehicleConfig
    from mjtestbed.sut.planning import PurePursuit

    hm = analysis.heightmap
    vehicle = vehicle or VehicleConfig(slope_max_deg=analysis.slope_max_deg)
    physics = physics or PhysicsConfig()
    route = np.asarray(route, np.float64)
    sx, sy = route[0]
    nxt = route[min(len(route) - 1, 3)]
    yaw = math.atan2(nxt[1] - sy, nxt[0] - sx) if len(route) > 1 else 0.0
    if start_yaw_rad is not None:
        yaw = float(start_yaw_rad)
    try:
        world = PhysicsWorld(
            hm, [Spawn(float(sx), float(sy), yaw)], vehicle=vehicle, config=physics
        )
    except PhysicsError as exc:
        failure = {
            "x_m": round(float(sx), 3),
            "y_m": round(float(sy), 3),
            "tick": 0,
            "cause": "spawn",
            **_point_info(analysis, float(sx), float(sy)),
            "heading_from_fall_line_deg": None,
            "roll_deg": None,
            "pitch_deg": None,
            "slip": None,
            "route_progress": 0.0,
            "error": str(exc),
        }
        return {"outcome": "stopped", "ticks": 0, "distance_m": 0.0, "failure": failure}
    follower = PurePursuit(route, max_speed_mps, max_yaw_rate_rps, goal_radius_m=goal_radius_m)
    soil = soil_traction(analysis)
    grid = SurfaceGrid(analysis) if soil is not None else None
    on_soil = [False]
    goal = route[-1]
    window: deque = deque(maxlen=max(2, round(_WINDOW_S / dt_s)))
    t = world.telemetry()[0]
    prev = np.asarray(t.position_m[:2], np.float64)
    distance = 0.0
    seg = np.linalg.norm(np.diff(route, axis=0), axis=1)
    route_len = float(seg.sum())
    for tick in range(1, max_ticks + 1):
        x, y = float(t.position_m[0]), float(t.position_m[1])
        v, w = follower.command(x, y, t.heading_rad)
        v = max(-max_speed_mps, min(max_speed_mps, v))
        w = max(-max_yaw_rate_rps, min(max_yaw_rate_rps, w))
        world.set_twist(0, v, w)
        apply_soil_to_tracks(world, soil, grid, on_soil, dt_s)
        world.advance(dt_s)
        t = world.telemetry()[0]
        xy = np.asarray(t.position_m[:2], np.float64)
        distance += float(np.linalg.norm(xy - prev))
        prev = xy
        window.append(t)
        if math.dist(xy, goal) <= goal_radius_m:
            return {
                "outcome": "completed",
                "ticks": tick,
                "distance_m": round(distance, 3),
                "failure": None,
            }
        if t.immobilised:
            x, y = float(xy[0]), float(xy[1])
            near = int(np.argmin(np.linalg.norm(route - xy, axis=1)))
            done = float(seg[:near].sum()) / route_len if route_len > 0 else 0.0
            failure = {
                "x_m": round(x, 3),
                "y_m": round(y, 3),
                "tick": tick,
                "cause": stop_cause(list(window)),
                **_point_info(analysis, x, y),
                "heading_from_fall_line_deg": round(
                    heading_from_fall_line_deg(hm, x, y, t.heading_rad), 2
                ),
                "roll_deg": round(float(t.roll_deg), 2),
                "pitch_deg": round(float(t.pitch_deg), 2),
                "slip": round(0.5 * (abs(t.slip_left) + abs(t.slip_right)), 3),
                "route_progress": round(done, 3),
            }
            return {
                "outcome": "stopped",
                "ticks": tick,
                "distance_m": round(distance, 3),
                "failure": failure,
            }
    return {
        "outcome": "timeout",
        "ticks": max_ticks,
        "distance_m": round(distance, 3),
        "failure": None,
    }


def audit_episode(params: dict[str, Any], seed: int) -> dict[str, Any]:
    """Task: plan one supply-run route on the classes and drive it in MuJoCo.

    Args:
        params: ``config`` (an episode config dict) and ``sut`` (a planner of :data:`PLANNERS`).
        seed: the episode seed (terrain, start and goal).

    Returns:
        :func:`drive_route`'s dict plus ``seed``, ``sut``, ``start``, ``goal``,
        ``route_points`` and ``route_max_slope_deg`` / ``route_max_footprint_slope_deg``
        (the steepest cells the route crosses); ``outcome`` is ``"no_route"`` when the
        planner finds none. After a redraw, ``seed`` is the seed of the draw that ran and
        ``skipped_draws`` lists ``{"seed", "reason"}`` of those skipped; ``outcome`` is
        ``"skipped"`` when all :data:`REDRAWS` + 1 were.
    """
    from mjtestbed.kernel.config import as_config
    from mjtestbed.kernel.kernel import LEAD_ID, mission_context_for
    from mjtestbed.kernel.mujoco_backend import MujocoBackend
    from mjtestbed.kernel.scenario import build_scenario
    from mjtestbed.sut.planners import default_request_pct, make_sut
    from mjtestbed.sut.planning import PlanningError

    cfg = as_config(params["config"])
    skipped: list[dict[str, Any]] = []
    for k in range(REDRAWS + 1):
        draw = seed if k == 0 else task_seed(seed, k)
        try:
            sc = build_scenario(cfg, draw)
            break
        except SamplingError as exc:
            skipped.append({"seed": int(draw), "reason": str(exc)})
    else:
        return {
            "seed": int(seed),
            "sut": params["sut"],
            "outcome": "skipped",
            "ticks": 0,
            "distance_m": 0.0,
            "failure": None,
            "route_points": 0,
            "skipped_draws": skipped,
        }
    seed = draw
    an = sc.analysis
    ctx = mission_context_for(
        sc,
        cfg,
        entity_id=LEAD_ID,
        request_pct=default_request_pct(
            params["sut"], cfg.greedy_request_pct, cfg.risk_aware_request_pct
        ),
        critical_fuel_pct=cfg.logistics.manager_config().critical_fuel_pct,
        seed=seed,
    )
    base = {
        "seed": int(seed),
        "sut": params["sut"],
        "start": [round(v, 3) for v in sc.start_xy],
        "goal": [round(v, 3) for v in sc.goal_xy],
        **({"skipped_draws": skipped} if skipped else {}),
    }
    sut = make_sut(params["sut"])
    try:
        sut.reset(ctx)
    except PlanningError as exc:
        return {
            **base,
            "outcome": "no_route",
            "ticks": 0,
            "distance_m": 0.0,
            "failure": None,
            "route_points": 0,
            "error": str(exc),
        }
    route = np.asarray(sut.route, np.float64)
    r, c = an._nearest_rc(route[:, 0], route[:, 1])
    backend = MujocoBackend.from_config(cfg, sc)
    res = drive_route(
        an,
        route,
        vehicle=backend.vehicle,
        physics=backend.physics,
        max_speed_mps=cfg.vehicle.max_speed_mps,
        max_yaw_rate_rps=cfg.vehicle.max_yaw_rate_rps,
        goal_radius_m=cfg.mission.goal_radius_m,
        dt_s=cfg.dt_s,
        max_ticks=cfg.mission.max_ticks,
        start_yaw_rad=sc.start_yaw_rad,  # as the kernel places it: facing the goal
    )
    out = {
        **base,
        **res,
        "route_points": len(route),
        "route_no_go_points": int(np.count_nonzero(an.classes[r, c] == TerrainClass.NO_GO)),
        "route_max_slope_deg": round(float(an.slope_deg[r, c].max()), 3),
        "route_max_footprint_slope_deg": round(float(an.mobility_slope_deg[r, c].max()), 3),
    }
    if an.soil is not None:  # the distinct cells the route crosses, by USCS type
        cells = np.unique(np.column_stack([r, c]), axis=0)
        names = soil_type_names(an, cells[:, 0], cells[:, 1])
        out["route_soil_cells"] = {n: names.count(n) for n in sorted(set(names))}
    return out


def audit_tasks(
    config: dict[str, Any], runs: int, seed: int = DEFAULT_SEED, sut: str = "greedy"
) -> list[Task]:
    """One task a run; run ``i`` has episode seed ``task_seed(seed, 20, i)``.

    Raises:
        ConfigError: for a bad run count or planner.
    """
    if runs < 1:
        raise ConfigError(f"runs={runs} must be >= 1")
    if sut not in PLANNERS:
        raise ConfigError(f"sut={sut!r} is not one of {', '.join(PLANNERS)} (planned on classes)")
    return [
        Task(
            key=f"consistency/{sut}/{i:05d}",
            params={"config": config, "sut": sut},
            seed=task_seed(seed, _SEED_BRANCH, i),
        )
        for i in range(runs)
    ]


def summarise(results: list[dict[str, Any] | None]) -> dict[str, Any]:
    """``{"runs", "testbed_failures", "by_cause", "by_outcome", "failures", "skipped_draws",
    "skipped_runs", "skips"}`` of the runs (ERROR rows, runs that raised, are left out:
    :func:`run_consistency` lists them in ``errors``). ``skips`` lists each skipped draw as
    ``{"run_seed", "seed", "reason"}``."""
    done = [r for r in results if r is not None and not is_error(r)]
    by_outcome: dict[str, int] = {}
    for r in done:
        by_outcome[r["outcome"]] = by_outcome.get(r["outcome"], 0) + 1
    failures = [{"seed": r["seed"], **r["failure"]} for r in done if r["failure"] is not None]
    by_cause = {c: sum(1 for f in failures if f["cause"] == c) for c in CAUSES}
    skips = [
        {"run_seed": (r["skipped_draws"][0]["seed"]), **d}
        for r in done
        for d in r.get("skipped_draws", [])
    ]
    out = {
        "runs": len(done),
        "testbed_failures": len(failures),
        "by_cause": by_cause,
        "by_outcome": dict(sorted(by_outcome.items())),
        "failures": failures,
        "skipped_draws": len(skips),
        "skipped_runs": sum(1 for r in done if r["outcome"] == "skipped"),
        "skips": skips,
    }
    if any("route_soil_cells" in r for r in done):
        out["by_soil"] = by_soil(done, failures)
    return out


def by_soil(done: list[dict[str, Any]], failures: list[dict[str, Any]]) -> dict[str, Any]:
    """``{type: {"route_cells", "failures", "by_cause"}}`` by USCS type: the distinct cells the
    routes crossed, and the failures on that type (by cause)."""
    out: dict[str, Any] = {}

    def row(name: str) -> dict[str, Any]:
        return out.setdefault(
            name, {"route_cells": 0, "failures": 0, "by_cause": dict.fromkeys(CAUSES, 0)}
        )

    for r in done:
        for name, n in r.get("route_soil_cells", {}).items():
            row(name)["route_cells"] += n
    for f in failures:
        rec = row(f.get("soil", "none"))
        rec["failures"] += 1
        rec["by_cause"][f["cause"]] += 1
    return dict(sorted(out.items()))


def run_consistency(
    config: dict[str, Any],
    *,
    runs: int,
    seed: int = DEFAULT_SEED,
    sut: str = "greedy",
    out_dir: Path | None = None,
    resume: bool = False,
    workers: int | None = None,
    backend: str = "local",
    ray_address: str | None = None,
    progress: bool = True,
    retry_errors: bool = False,
) -> dict[str, Any]:
    """Run the audit over ``runs`` seeds and return :func:`summarise`'s dict (plus settings).

    ``out_dir`` receives ``episodes.jsonl`` (one record a run; ``resume`` skips the finished
    ones), as :func:`mjtestbed.experiments.runner.run_tasks` writes it.
    """
    tasks = audit_tasks(config, runs, seed, sut)
    results = run_tasks(
        audit_episode,
        tasks,
        out_dir=out_dir,
        resume=resume,
        workers=workers,
        backend=backend,
        ray_address=ray_address,
        progress=progress,
        description="consistency audit",
        retry_errors=retry_errors,
    )
    out = summarise(results)
    out.update(
        {
            "seed": seed,
            "sut": sut,
            "errors": error_rows(tasks, results),
            "episodes": [r for r in results if r is not None and not is_error(r)],
        }
    )
    return out


def state_key(wetness: float) -> str:
    """The name of a moisture state in the results and its folder: ``w0``, ``w0.5``, ``w1``."""
    return f"w{float(wetness):g}"


def run_consistency_states(
    config: dict[str, Any],
    states: list[float],
    *,
    out_dir: Path | None = None,
    **kwargs: Any,
) -> dict[str, Any]:
    """Run the audit once per moisture state: the whole map at each wetness of ``states``.

    Each state is :func:`run_consistency` on ``config`` with ``terrain.soil.wetness`` set (the
    same run seeds in every state), its ``episodes.jsonl`` in ``out_dir/<state_key>/``. Returns
    the totals over the states (``runs``, ``testbed_failures``, ``by_cause``, ``by_outcome``,
    ``failures`` and ``skips`` with their ``state``, ...) and ``by_state``: per state its
    ``wetness`` and :func:`summarise`'s counts with ``by_soil``.

    Raises:
        ConfigError: ``config`` has no soil layer, or a state is not in [0, 1].
    """
    from mjtestbed.kernel.config import as_config

    cfg = as_config(config)
    if cfg.terrain.soil is None or not cfg.terrain.soil.active:
        raise ConfigError("moisture states need a soil layer (terrain.soil, --soil-climate)")
    if not states:
        raise ConfigError("moisture states: none given")
    keys = ("runs", "testbed_failures", "by_cause", "by_outcome", "skipped_draws", "skipped_runs")
    by_state: dict[str, Any] = {}
    failures: list[dict[str, Any]] = []
    skips: list[dict[str, Any]] = []
    errors: list[dict[str, Any]] = []
    for w in states:
        key = state_key(w)
        state_cfg = cfg.override({"terrain.soil.wetness": float(w)}).model_dump(mode="json")
        res = run_consistency(
            state_cfg, out_dir=None if out_dir is None else Path(out_dir) / key, **kwargs
        )
        by_state[key] = {
            "wetness": float(w),
            **{k: res[k] for k in keys},
            "by_soil": res.get("by_soil", {}),
        }
        failures += [{"state": key, **f} for f in res["failures"]]
        skips += [{"state": key, **s} for s in res["skips"]]
        errors += [{**e, "key": f"{key}/{e['key']}"} for e in res["errors"]]
    by_outcome: dict[str, int] = {}
    for s in by_state.values():
        for k, n in s["by_outcome"].items():
            by_outcome[k] = by_outcome.get(k, 0) + n
    return {
        "runs": sum(s["runs"] for s in by_state.values()),
        "testbed_failures": len(failures),
        "by_cause": {c: sum(s["by_cause"][c] for s in by_state.values()) for c in CAUSES},
        "by_outcome": dict(sorted(by_outcome.items())),
        "failures": failures,
        "skipped_draws": len(skips),
        "skipped_runs": sum(s["skipped_runs"] for s in by_state.values()),
        "skips": skips,
        "by_state": by_state,
        "seed": res["seed"],
        "sut": res["sut"],
        "errors": errors,
    }


def soil_moisture_states() -> list[float]:
    """The default moisture states: those of the measured gradeability table (dry ...
    saturated, :data:`mjtestbed.experiments.soil_gradeability.MOISTURE`)."""
    from mjtestbed.experiments.soil_gradeability import MOISTURE

    return list(MOISTURE)
