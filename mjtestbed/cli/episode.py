"""``mjtestbed episode run``: one headless supply-run episode, optionally recorded for rerun."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from mjtestbed.cli.options import (
    BBOX_CRS_HELP,
    BBOX_HELP,
    SET_HELP,
    SUT_SPIN_US,
    TERRAIN_FILE_HELP,
    SutCmdOption,
    SutConnectOption,
    SutDeadlineOption,
    SutEndpointOption,
    SutSpinOption,
    ao_terrain,
    parse_set,
    sut_link_of,
)
from mjtestbed.errors import ConfigError

app = typer.Typer(help="Run supply-run episodes.", no_args_is_help=True)

SUMMARY_KEYS = (
    "outcome",
    "ticks",
    "fuel_on_arrival_pct",
    "distance_m",
    "service",
    "hull_collisions",
    "mean_slip",
    "seed",
    "config_hash",
)
"""The keys the issue asks ``--json`` to print (it prints a few more after them)."""


@app.command("run")
def run(
    case: Annotated[
        Path | None,
        typer.Option(help="Replay a campaign case file (DIR/cases/NNNN.toml) and compare."),
    ] = None,
    config: Annotated[
        Path | None,
        typer.Option(help="Episode TOML (default: the shipped experiments/supply_run.toml)."),
    ] = None,
    preset: Annotated[
        str | None, typer.Option(help="Terrain preset, replacing the config's terrain.")
    ] = None,
    terrain_file: Annotated[
        Path | None, typer.Option("--terrain-file", help=TERRAIN_FILE_HELP)
    ] = None,
    bbox: Annotated[str | None, typer.Option("--bbox", help=BBOX_HELP)] = None,
    bbox_crs: Annotated[str, typer.Option("--bbox-crs", help=BBOX_CRS_HELP)] = "lonlat",
    seed: Annotated[int, typer.Option(min=0, help="Episode seed.")] = 0,
    sut: Annotated[str | None, typer.Option(help="SUT: greedy, risk_aware or direct.")] = None,
    backend: Annotated[
        str | None, typer.Option(help="Physics backend: mujoco, kinematic or warp (MuJoCo Warp).")
    ] = None,
    device: Annotated[
        str | None,
        typer.Option(
            help="Warp device for --backend warp: cpu or cuda (default: cuda if present)."
        ),
    ] = None,
    record: Annotated[
        Path | None, typer.Option(help="Write a rerun recording (.rrd) here.")
    ] = None,
    set_: Annotated[
        list[str] | None,
        typer.Option("--set", help=SET_HELP),
    ] = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the summary as one JSON object.")
    ] = False,
    json_out: Annotated[
        Path | None,
        typer.Option("--json-out", help="Also write the --json object to this file."),
    ] = None,
    sut_cmd: SutCmdOption = None,
    sut_endpoint: SutEndpointOption = None,
    sut_deadline: SutDeadlineOption = 1.0,
    sut_connect_timeout: SutConnectOption = 10.0,
    sut_spin_us: SutSpinOption = SUT_SPIN_US,
) -> None:
    """Run one supply run: start on a corridor, reach key terrain, resupply on request."""
    if case is not None:  # the case file fixes config, seed, SUT and backend
        from mjtestbed.campaigns.cases import replay_command

        given = {"config": config, "preset": preset, "seed": seed, "sut": sut, "backend": backend}
        return replay_command(case, record=record, as_json=as_json, others={**given, "set": set_})
    from mjtestbed.kernel import load_config, run_episode
    from mjtestbed.sut.remote import close_worker_suts

    link = sut_link_of(
        sut_cmd, sut_endpoint, sut_deadline, sut_connect_timeout, sut_spin_us, sut=sut
    )
    cfg = load_config(config)
    updates = parse_set(set_ or [])
    if preset is not None:
        updates.update({"terrain.preset": preset, "terrain.procedural": None, "terrain.file": None})
    ao = ao_terrain(terrain_file, bbox, bbox_crs)
    if ao is not None:
        if preset is not None:
            raise ConfigError("--preset and --terrain-file both name the map: give one")
        updates.update({"terrain.preset": None, "terrain.procedural": None, "terrain.size": None})
        updates.update({f"terrain.{k}": v for k, v in ao.items()})
    if sut is not None:
        updates["sut"] = sut
    if backend is not None:
        if backend not in ("mujoco", "kinematic", "warp"):
            raise ConfigError(f"--backend {backend!r} must be mujoco, kinematic or warp")
        updates["backend"] = backend
    if device is not None:
        from mjtestbed.batch.device import select_device

        select_device(device)
    if updates:
        cfg = cfg.override(updates)
    try:
        summary = run_episode(cfg, seed, record=record, sut_link=link).to_dict()
    finally:
        close_worker_suts()
    ordered = {k: summary[k] for k in SUMMARY_KEYS}
    ordered.update({k: v for k, v in summary.items() if k not in ordered})
    if json_out is not None:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        json_out.write_text(json.dumps(ordered) + "\n", encoding="utf-8")
    if as_json:
        sys.stdout.write(json.dumps(ordered) + "\n")
        return
    # Plain text, not rich: paths stay whole on narrow terminals and in logs.
    text = human_summary(ordered, record=record, json_out=json_out, tank_l=cfg.logistics.tank_l)
    sys.stdout.write(text + "\n")


def human_summary(
    s: dict[str, Any],
    *,
    record: Path | None = None,
    json_out: Path | None = None,
    tank_l: float | None = None,
) -> str:
    """A few lines a person reads: outcome, fuel, services, route, and where the files are.

    Args:
        s: the ``--json`` object (``EpisodeSummary.to_dict()``).
        record: the ``.rrd`` recording written, if any.
        json_out: the file the ``--json`` object was written to, if any.
        tank_l: the config's tank capacity (``logistics.tank_l``): fuel is then also given in
            litres.
    """

    def amount(pct: float) -> str:
        return f"{pct:.1f} %" if tank_l is None else f"{pct:.1f} % ({pct * tank_l / 100.0:.0f} L)"

    outcome = s["outcome"]
    how = "reached the goal" if outcome == "COMPLETED" else s["reason"]
    lines = [
        f"Supply run {outcome}: {how} after {s['ticks']} ticks ({s['sim_time_s']:.1f} s simulated)",
        f"  {s['sut']} SUT on {s['backend']} physics, seed {s['seed']}, "
        f"scenario {s['scenario_id']} (config {s['config_hash']})",
    ]
    if s["fuel_on_arrival_pct"] is not None:
        fuel = f"arrived with {amount(s['fuel_on_arrival_pct'])}"
    else:
        fuel = f"{amount(s['final_fuel_pct'])} left at the end"
    lines.append(
        f"  fuel:     {fuel} (burnt {amount(s['burn_total_pct'])}, "
        f"refilled {amount(s['refill_total_pct'])})"
    )
    svc = s["service"]
    trials = svc["success"] + svc["denial"] + svc["latency"]
    lines.append(
        f"  services: {trials} resupply request{'s' if trials != 1 else ''} served: "
        f"{svc['success']} delivered, {svc['latency']} delayed, {svc['denial']} denied"
    )
    lines.append(
        f"  route:    {s['distance_m']:.0f} m driven ({s['straight_distance_m']:.0f} m "
        f"straight), {s['hull_collisions']} hull collisions, mean slip {s['mean_slip']:.2f}"
    )
    if s.get("sut_fault"):
        lines.append(f"  SUT fault: {s['sut_fault']}")
    if record is not None:
        lines.append(f"  recording: {record}")
        lines.append(f"  open it:   mjtestbed replay {record}")
    if json_out is not None:
        lines.append(f"  summary:   {json_out} (the --json object)")
    return "\n".join(lines)


def register(root: typer.Typer) -> None:
    """Attach ``episode``, ``replay`` and ``sil`` to the root app."""
    from mjtestbed.cli.replay import replay
    from mjtestbed.cli.sil import sil

    root.add_typer(app, name="episode")
    root.command("replay")(replay)
    root.command("sil")(sil)
