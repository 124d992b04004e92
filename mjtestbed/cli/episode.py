"""``mjtestbed episode run``: one headless supply-run episode, optionally recorded for rerun."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from mjtestbed.cli import soil_options as soil_opt
from mjtestbed.cli.options import (
    BBOX_CRS_HELP,
    BBOX_HELP,
    DEPRECATED_BACKEND_HELP,
    DEVICE_HELP,
    SET_HELP,
    SUT_SPIN_US,
    TERRAIN_FILE_HELP,
    FailOnFaultOption,
    SutCmdOption,
    SutConnectOption,
    SutDeadlineOption,
    SutEndpointOption,
    SutSpinOption,
    SutStartOption,
    ao_terrain,
    exit_on_sut_faults,
    parse_set,
    physics_flag,
    preset_help,
    sut_link_of,
)
from mjtestbed.errors import ConfigError
from mjtestbed.runtime.resources import prepare_output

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


@app.command(
    "run", epilog="Example: mjtestbed episode run --seed 3 --physics kinematic --record out/ep.rrd"
)
def run(
    case: Annotated[
        Path | None,
        typer.Option(
            help="Replay a campaign case file (DIR/cases/NNNN.toml) and compare (default: none)."
        ),
    ] = None,
    config: Annotated[
        Path | None,
        typer.Option(help="Episode TOML (default: the shipped experiments/supply_run.toml)."),
    ] = None,
    preset: Annotated[
        str | None,
        typer.Option(help=preset_help("A terrain preset replacing the config's map", "none")),
    ] = None,
    terrain_file: Annotated[
        Path | None, typer.Option("--terrain-file", help=TERRAIN_FILE_HELP)
    ] = None,
    bbox: Annotated[str | None, typer.Option("--bbox", help=BBOX_HELP)] = None,
    bbox_crs: Annotated[str, typer.Option("--bbox-crs", help=BBOX_CRS_HELP)] = "lonlat",
    seed: Annotated[int, typer.Option(min=0, help="Episode seed.")] = 0,
    sut: Annotated[
        str | None,
        typer.Option(help="SUT: greedy, replanning, risk_aware or direct (default: the config's)."),
    ] = None,
    physics: Annotated[
        str | None,
        typer.Option(
            help="Physics: mujoco, kinematic or warp (MuJoCo Warp; default: the config's)."
        ),
    ] = None,
    backend: Annotated[
        str | None, typer.Option("--backend", hidden=True, help=DEPRECATED_BACKEND_HELP)
    ] = None,
    device: Annotated[str | None, typer.Option(help=DEVICE_HELP)] = None,
    record: Annotated[
        Path | None,
        typer.Option(help="Write a rerun recording (.rrd) here (default: none: no recording)."),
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
        typer.Option(
            "--json-out", help="Also write the --json object to this file (default: none)."
        ),
    ] = None,
    progress: Annotated[
        bool | None,
        typer.Option(
            "--progress/--no-progress",
            help="A progress line on stderr (tick, simulated time, fuel) every 2 s of a long "
            "episode (default: on when stderr is a terminal).",
            show_default=False,
        ),
    ] = None,
    sut_cmd: SutCmdOption = None,
    sut_endpoint: SutEndpointOption = None,
    sut_deadline: SutDeadlineOption = 1.0,
    sut_connect_timeout: SutConnectOption = 10.0,
    sut_spin_us: SutSpinOption = SUT_SPIN_US,
    sut_start_timeout: SutStartOption = 30.0,
    fail_on_fault: FailOnFaultOption = False,
    soil_climate: str | None = soil_opt.CLIMATE,
    soil_file: Path | None = soil_opt.FILE,
    soil_lookup: Path | None = soil_opt.LOOKUP,
    soil_texture: str | None = soil_opt.TEXTURE,
    soil_table: Path | None = soil_opt.TABLE,
    soil_rain: str | None = soil_opt.RAIN,
) -> None:
    """Run one supply run: start on a corridor, reach key terrain, resupply on request.

    With a --soil-* option the classes every layer sees are soil- and moisture-aware
    (docs/soil.md); they replace the config's terrain.soil section.
    """
    backend = physics_flag(physics, backend)
    if record is not None:
        prepare_output(record, flag="--record")
    if json_out is not None:
        prepare_output(json_out, flag="--json-out")
    if case is not None:  # the case file fixes config, seed, SUT and backend
        from mjtestbed.campaigns.cases import replay_command

        given = {"config": config, "preset": preset, "seed": seed, "sut": sut, "physics": backend}
        return replay_command(case, record=record, as_json=as_json, others={**given, "set": set_})
    from mjtestbed.kernel import load_config, run_episode
    from mjtestbed.sut.remote import close_worker_suts

    link = sut_link_of(
        sut_cmd, sut_endpoint, sut_deadline, sut_connect_timeout, sut_spin_us, sut=sut,
        start_timeout_s=sut_start_timeout,
    )  # fmt: skip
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
    updates.update(
        soil_opt.soil_overrides(
            soil_climate, soil_file, soil_lookup, soil_texture, soil_table, soil_rain
        )
    )
    if sut is not None:
        updates["sut"] = sut
    if backend is not None:
        if backend not in ("mujoco", "kinematic", "warp"):
            raise ConfigError(f"--physics {backend!r} must be mujoco, kinematic or warp")
        updates["backend"] = backend
    if device is not None:
        from mjtestbed.physics.warp_device import select_device

        select_device(device)
    if updates:
        cfg = cfg.override(updates)
    shown = TickProgress(cfg.mission.max_ticks, cfg.mission.control_rate_hz, enabled=progress)
    try:
        summary = run_episode(cfg, seed, record=record, sut_link=link, on_tick=shown).to_dict()
    except KeyboardInterrupt:
        shown.close()
        _interrupted(shown.tick, record)
    finally:
        shown.close()
        close_worker_suts()
    ordered = {k: summary[k] for k in SUMMARY_KEYS}
    ordered.update({k: v for k, v in summary.items() if k not in ordered})
    if json_out is not None:
        json_out.write_text(json.dumps(ordered) + "\n", encoding="utf-8")
    if as_json:
        sys.stdout.write(json.dumps(ordered) + "\n")
    else:  # plain text, not rich: paths stay whole on narrow terminals and in logs
        text = human_summary(ordered, record=record, json_out=json_out, tank_l=cfg.logistics.tank_l)
        sys.stdout.write(text + "\n")
    exit_on_sut_faults([ordered["outcome"]], fail_on_fault)


class TickProgress:
    """The ``on_tick`` of a single episode: a progress line on stderr every ``every_s`` seconds.

    On a terminal the line is rewritten in place and cleared at the end; elsewhere (a log, a
    pipe) each update is a line of its own. Nothing is shown before ``every_s`` has passed, so
    a short episode prints nothing.

    Args:
        max_ticks: the episode's tick limit (``mission.max_ticks``).
        rate_hz: ticks a simulated second.
        enabled: show it (None: when stderr is a terminal).
        every_s: wall-clock seconds between updates.
    """

    def __init__(
        self, max_ticks: int, rate_hz: float, *, enabled: bool | None, every_s: float = 2.0
    ) -> None:
        import time

        self._clock = time.monotonic
        self.max_ticks, self.rate_hz, self.every_s = max_ticks, rate_hz, every_s
        self.tty = sys.stderr.isatty()
        self.enabled = self.tty if enabled is None else enabled
        self.tick = 0
        self._t0 = self._clock()
        self._next = self._t0 + every_s
        self._drawn = False

    def __call__(self, record: Any) -> None:
        self.tick = record.tick
        if not self.enabled or self._clock() < self._next:
            return
        self._next = self._clock() + self.every_s
        fuel = next((e.fuel_pct for e in record.manifest.entities if e.id == "vehicle-0"), None)
        line = (
            f"episode: tick {self.tick}/{self.max_ticks} ({self.tick / self.rate_hz:.1f} s "
            f"simulated, {self._clock() - self._t0:.0f} s wall)"
            + (f", fuel {fuel:.1f} %" if fuel is not None else "")
        )
        sys.stderr.write(f"\r{line}\x1b[K" if self.tty else line + "\n")
        sys.stderr.flush()
        self._drawn = True

    def close(self) -> None:
        """Clear the terminal's progress line (once)."""
        if self._drawn and self.tty:
            sys.stderr.write("\r\x1b[K")
            sys.stderr.flush()
        self._drawn = False


def _interrupted(tick: int, record: Path | None) -> None:
    """Ctrl-C (or SIGTERM) during the episode: say where it stopped, then exit 130."""
    from rich.console import Console

    kept = (
        f"; the recording {record} is kept and marked incomplete (it has no summary; "
        f"`mjtestbed replay {record} --check` names its last tick)"
        if record is not None
        else ""
    )
    Console(stderr=True, soft_wrap=True).print(
        f"[yellow]interrupted:[/] the episode stopped after tick {tick}{kept}", highlight=False
    )
    raise typer.Exit(130) from None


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
        f"refilled {amount(s['refill_total_pct'])}: sums over the run, in % of a full tank)"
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
    w = s.get("weather")
    if w is not None:
        no_go = w["no_go_fraction"]
        lines.append(
            f"  weather:  {w['rain_mm']:.0f} mm of rain in {w['updates']} moisture updates; "
            f"NO_GO {100 * no_go['start']:.1f} % -> {100 * no_go['end']:.1f} % of the map, "
            f"{len(w['reclassifications'])} reclassifications (terrain revision "
            f"{w['terrain_revision']})"
        )
    if s.get("vehicles"):
        lines[0] = f"Fleet mission {outcome}: {s['reason']} after {s['ticks']} ticks"
        lines.append(
            f"  vehicles: {len(s['vehicles'])} (the fuel, services and route above are the first's)"
        )
        lines.extend(_vehicle_line(v) for v in s["vehicles"])
    if record is not None:
        lines.append(f"  recording: {record}")
        lines.append(f"  open it:   mjtestbed replay {record}")
    if json_out is not None:
        lines.append(f"  summary:   {json_out} (the --json object)")
    return "\n".join(lines)


def _vehicle_line(v: dict) -> str:
    """One fleet unit in a line: id, platform, outcome, distance and fuel."""
    fuel = v["fuel_on_arrival_pct"] if v["fuel_on_arrival_pct"] is not None else v["final_fuel_pct"]
    return (
        f"    {v['id']:<12} {v['platform'] or '':<16} {v['outcome'] or 'running':<12} "
        f"{v['distance_m']:6.0f} m  fuel {fuel:5.1f} %  {v['reason']}"
    )


def register(root: typer.Typer) -> None:
    """Attach ``episode``, ``replay`` and ``sil`` to the root app."""
    from mjtestbed.cli.replay import replay
    from mjtestbed.cli.sil import sil

    root.add_typer(app, name="episode")
    root.command("replay", epilog="Example: mjtestbed replay out/ep.rrd --web")(replay)
    root.command("sil", epilog="Example: mjtestbed sil --physics kinematic --duration 10")(sil)
