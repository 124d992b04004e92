"""``mjtestbed experiment {a,b,sensitivity}``: the paper's experiments, one command each."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Any

import typer
from rich.console import Console

from mjtestbed.cli import soil_options as soil_opt
from mjtestbed.cli.options import (
    BBOX_CRS_HELP,
    BBOX_HELP,
    DEVICE_HELP,
    FAIL_ON_FAULT_HELP,
    RETRY_ERRORS_HELP,
    SUT_CMD_HELP,
    SUT_CONNECT_HELP,
    SUT_DEADLINE_HELP,
    SUT_ENDPOINT_HELP,
    SUT_SPIN_HELP,
    SUT_SPIN_US,
    SUT_START_HELP,
    TERRAIN_FILE_HELP,
    ao_terrain,
    check_retry,
    exit_if_errors,
    exit_on_sut_faults,
    hold_output_folder,
    saved_on_interrupt,
    sut_link_of,
    workers_help,
)
from mjtestbed.errors import ConfigError

app = typer.Typer(
    help="Run the paper's experiments (A: spawn validity, B: logistics stress, sensitivity).",
    no_args_is_help=True,
)
_err = Console(stderr=True)

_CONFIG = typer.Option(None, "--config", help="Experiment TOML (default: the shipped one).")
_SEED = typer.Option(
    None, "--seed", help="Root seed of the SeedSequence tree (default: the config's seed)."
)
_RUNS = typer.Option(
    None,
    "--runs",
    help="Spawns per method (A) or runs per condition (B, sweep) (default: the config's runs).",
)
_WORKERS = typer.Option(None, "--workers", help=workers_help("; 1 with --sut-endpoint"))
_BACKEND = typer.Option("local", "--backend", help="local (process pool) or ray.")
_RAY = typer.Option(None, "--ray-address", help="Ray address (default $RAY_ADDRESS, else local).")
_PHYSICS = typer.Option(
    None, "--physics", help="mujoco, kinematic or warp (MuJoCo Warp batch; default: the config's)."
)
_DEVICE = typer.Option(None, "--device", help=DEVICE_HELP)
_OUT = typer.Option(None, "--out", help="Output folder (default out/experiments/<name>).")
_RESUME = typer.Option(False, "--resume", help="Skip the episodes already finished in --out.")
_RETRY = typer.Option(False, "--retry-errors", help=RETRY_ERRORS_HELP)
_JSON = typer.Option(False, "--json", help="Print the results as one JSON object on stdout.")
_PROGRESS = typer.Option(True, "--progress/--no-progress", help="Show a progress bar.")
_SUT_CMD = typer.Option(None, "--sut-cmd", help=SUT_CMD_HELP)
_SUT_ENDPOINT = typer.Option(None, "--sut-endpoint", help=SUT_ENDPOINT_HELP)
_SUT_DEADLINE = typer.Option(1.0, "--sut-deadline", help=SUT_DEADLINE_HELP)
_SUT_CONNECT = typer.Option(10.0, "--sut-connect-timeout", help=SUT_CONNECT_HELP)
_SUT_SPIN = typer.Option(SUT_SPIN_US, "--sut-spin-us", help=SUT_SPIN_HELP)
_SUT_START = typer.Option(30.0, "--sut-start-timeout", help=SUT_START_HELP)
_FAIL_ON_FAULT = typer.Option(False, "--fail-on-fault", help=FAIL_ON_FAULT_HELP)
_TERRAIN_FILE = typer.Option(None, "--terrain-file", help=TERRAIN_FILE_HELP)
_BBOX = typer.Option(None, "--bbox", help=BBOX_HELP)
_BBOX_CRS = typer.Option("lonlat", "--bbox-crs", help=BBOX_CRS_HELP)


def _load(
    name: str,
    config: Path | None,
    seed: int | None,
    runs: int | None,
    ao: dict | None = None,
    soil: dict | None = None,
) -> Any:
    """The experiment's config with the command line's seed, runs, AO and soil (``soil``: the
    ``{"terrain.soil": ...}`` override of the ``--soil-*`` options, or None)."""
    from mjtestbed.experiments.config import deep_merge, load_experiment_config
    from mjtestbed.experiments.episodes import AO_CLEARS

    cfg = load_experiment_config(name, config)
    updates: dict[str, Any] = {}
    if ao is not None:  # --terrain-file/--bbox: the AO replaces the map of every episode
        if hasattr(cfg, "terrain"):
            updates["terrain"] = {**cfg.terrain.model_dump(mode="json"), **ao}
        if hasattr(cfg, "terrains"):  # C: the AO is the one terrain of the axis
            updates["terrains"] = [{"name": "ao", **ao}]
        elif hasattr(cfg, "episode"):
            updates["episode"] = deep_merge(cfg.episode, {"terrain": {**AO_CLEARS, **ao}})
    if soil:  # --soil-*: every episode on that soil layer (None: the slope alone)
        if not hasattr(cfg, "episode"):
            raise ConfigError(
                f"experiment {name} judges spawns on the slope classes of its own terrain (the "
                "paper's Table 1); --soil-* apply to experiments b, c and sensitivity"
            )
        episode = updates.get("episode", cfg.episode)
        updates["episode"] = deep_merge(episode, {"terrain": {"soil": soil["terrain.soil"]}})
    if seed is not None:
        if seed < 0:
            raise ConfigError(f"--seed={seed} is below 0")
        updates["seed"] = seed
    if runs is not None:
        if runs < 1:
            raise ConfigError(f"--runs={runs} is below 1")
        updates["runs"] = runs
    if updates:
        from mjtestbed.experiments.config import parse_experiment_config

        cfg = parse_experiment_config(name, {**cfg.model_dump(mode="json"), **updates})
    return cfg


def _check(backend: str, physics: str | None) -> None:
    if backend not in ("local", "ray"):
        raise ConfigError(f"--backend={backend!r} is not one of local, ray")
    if physics is not None and physics not in ("mujoco", "kinematic", "warp"):
        raise ConfigError(f"--physics={physics!r} is not one of mujoco, kinematic, warp")


def _run(
    name: str,
    config: Path | None,
    seed: int | None,
    runs: int | None,
    workers: int | None,
    backend: str,
    ray_address: str | None,
    physics: str | None,
    out: Path | None,
    resume: bool,
    as_json: bool,
    progress: bool,
    link: Any = None,
    ao: dict | None = None,
    retry_errors: bool = False,
    fail_on_fault: bool = False,
    soil: dict | None = None,
) -> None:
    from mjtestbed.experiments import a, b, c, report, sensitivity
    from mjtestbed.sut.remote import close_worker_suts

    _check(backend, physics)
    check_retry(retry_errors, resume)
    if link is not None:
        if name == "a":
            raise ConfigError(
                "experiment a drives no SUT (it judges spawn points, then probes them with a "
                "fixed uphill drive); --sut-cmd/--sut-endpoint apply to experiments b, c and "
                "sensitivity"
            )
        if link.cmd is None:  # one endpoint, one waiting SUT: one worker, in this process
            if backend != "local" or (workers is not None and workers != 1):
                raise ConfigError(
                    "--sut-endpoint serves one SUT: run with --workers 1 and --backend local, "
                    "or let the testbed launch one SUT per worker with --sut-cmd"
                )
            workers = 1
    cfg = _load(name, config, seed, runs, ao, soil)
    out_dir = Path(out) if out is not None else Path("out") / "experiments" / name
    hold_output_folder(out_dir, f"experiment {name}")
    kwargs: dict[str, Any] = {
        "out_dir": out_dir,
        "resume": resume,
        "workers": workers,
        "backend": backend,
        "ray_address": ray_address,
        "progress": progress,
        "retry_errors": retry_errors,
    }
    t0 = time.perf_counter()
    sut_link = link.to_dict() if link is not None else None
    try:
        with saved_on_interrupt(out_dir, "episodes"):
            if name == "a":
                res = a.run_a(cfg, physics=physics or "mujoco", **kwargs)
            elif name == "b":
                res = b.run_b(cfg, physics=physics, sut_link=sut_link, **kwargs)
            elif name == "c":
                res = c.run_c(cfg, physics=physics, sut_link=sut_link, **kwargs)
            else:
                res = sensitivity.run_sensitivity(cfg, physics=physics, sut_link=sut_link, **kwargs)
    finally:
        close_worker_suts()
    wall = time.perf_counter() - t0
    run = {
        "workers": workers,
        "backend": backend,
        "physics": physics or ("mujoco" if name == "a" else cfg.physics),
        "resume": resume,
        "sut_link": sut_link,
        "wall_s": round(wall, 2),
        "out": str(out_dir),
    }
    files = report.write_outputs(
        name, res, out_dir, config=cfg.model_dump(mode="json"), run=run, command=sys.argv
    )
    if as_json:
        sys.stdout.write(json.dumps(report.public(res), indent=2) + "\n")
    else:
        failed = [c for c in res["checks"] if c["passed"] is False]  # None: too few runs
        _err.print(f"wrote {len(files)} files to {out_dir} in {wall:.1f} s")
        sys.stdout.write((out_dir / "tables.md").read_text())
        if failed:
            _err.print(f"[yellow]{len(failed)} shape check(s) failed[/]; see tables.md")
        unjudged = [c for c in res["checks"] if c["passed"] is None]
        if unjudged:
            _err.print(
                f"{len(unjudged)} statistical check(s): not enough runs to judge (more --runs "
                "judge them)"
            )
    exit_if_errors(res["errors"], out_dir)
    exit_on_sut_faults((r["outcome"] for r in res.get("_episodes", ())), fail_on_fault)


def _register_command(name: str, summary: str) -> None:
    """Add ``mjtestbed experiment NAME``; the three experiments share one set of options."""

    def command(
        config: Path | None = _CONFIG,
        seed: int | None = _SEED,
        runs: int | None = _RUNS,
        workers: int | None = _WORKERS,
        backend: str = _BACKEND,
        ray_address: str | None = _RAY,
        physics: str | None = _PHYSICS,
        out: Path | None = _OUT,
        resume: bool = _RESUME,
        retry_errors: bool = _RETRY,
        as_json: bool = _JSON,
        progress: bool = _PROGRESS,
        sut_cmd: str | None = _SUT_CMD,
        sut_endpoint: str | None = _SUT_ENDPOINT,
        sut_deadline: float = _SUT_DEADLINE,
        sut_connect_timeout: float = _SUT_CONNECT,
        sut_spin_us: float = _SUT_SPIN,
        sut_start_timeout: float = _SUT_START,
        fail_on_fault: bool = _FAIL_ON_FAULT,
        terrain_file: Path | None = _TERRAIN_FILE,
        bbox: str | None = _BBOX,
        bbox_crs: str = _BBOX_CRS,
        device: str | None = _DEVICE,
        soil_climate: str | None = soil_opt.CLIMATE,
        soil_file: Path | None = soil_opt.FILE,
        soil_lookup: Path | None = soil_opt.LOOKUP,
        soil_texture: str | None = soil_opt.TEXTURE,
        soil_table: Path | None = soil_opt.TABLE,
        soil_rain: str | None = soil_opt.RAIN,
    ) -> None:
        if device is not None:
            from mjtestbed.physics.warp_device import select_device

            select_device(device)
        link = sut_link_of(
            sut_cmd, sut_endpoint, sut_deadline, sut_connect_timeout, sut_spin_us,
            start_timeout_s=sut_start_timeout,
        )  # fmt: skip
        ao = ao_terrain(terrain_file, bbox, bbox_crs)
        soil = soil_opt.soil_overrides(
            soil_climate, soil_file, soil_lookup, soil_texture, soil_table, soil_rain
        )
        _run(
            name, config, seed, runs, workers, backend, ray_address, physics, out, resume,
            as_json, progress, link, ao, retry_errors, fail_on_fault, soil,
        )  # fmt: skip

    command.__doc__ = summary
    example = f"mjtestbed experiment {name} --physics kinematic --runs 4 --out out/{name}"
    app.command(name, epilog=f"Example: {example}")(command)


_register_command(
    "a", "Experiment A: uniform-random vs terrain-aware spawns on high_relief, plus MuJoCo probes."
)
_register_command("b", "Experiment B: permissive (0%) vs contested (40% interdiction) supply runs.")
_register_command(
    "c",
    "Experiment C: logistics planners nearest vs covered, tankers and depots, across threat "
    "densities.",
)
_register_command(
    "sensitivity",
    "Sensitivity: θ_max 15-45°, key percentile 50-95, interdiction 0-60% for each planner.",
)
