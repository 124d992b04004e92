"""``mjtestbed campaign run SPACE.toml``: search a scenario space for STL violations."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from mjtestbed.cli import soil_options as soil_opt
from mjtestbed.cli.options import (
    BBOX_CRS_HELP,
    BBOX_HELP,
    DEVICE_HELP,
    RETRY_ERRORS_HELP,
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
    check_retry,
    exit_if_errors,
    exit_on_sut_faults,
    hold_output_folder,
    parse_set,
    saved_on_interrupt,
    sut_link_of,
    workers_help,
)
from mjtestbed.errors import ConfigError

app = typer.Typer(
    help="Validation campaigns: search a scenario space for the SUT's failures.",
    no_args_is_help=True,
)
_err = Console(stderr=True)


@app.command(
    "run",
    epilog="Example: mjtestbed campaign run supply_run --physics kinematic --budget 8 "
    "--out out/campaign",
)
def run(
    space: Annotated[
        str, typer.Argument(help="Scenario space TOML, or a shipped space name (supply_run).")
    ],
    method: Annotated[
        str,
        typer.Option(
            help="random, sobol, lhs, optuna-tpe (optuna), optuna-cmaes, local, cross-entropy (ce)."
        ),
    ] = "random",
    budget: Annotated[int, typer.Option(min=1, help="Episodes to evaluate.")] = 100,
    out: Annotated[
        Path | None, typer.Option(help="Output folder (default out/campaigns/<space>).")
    ] = None,
    sut: Annotated[
        str | None,
        typer.Option(help="SUT: greedy, replanning, risk_aware or direct (default: space's)."),
    ] = None,
    physics: Annotated[
        str | None,
        typer.Option(help="mujoco, kinematic or warp (MuJoCo Warp; default: the space's)."),
    ] = None,
    device: Annotated[str | None, typer.Option(help=DEVICE_HELP)] = None,
    seed: Annotated[int, typer.Option(min=0, help="Root seed (method and episode seeds).")] = 0,
    require: Annotated[
        list[str] | None,
        typer.Option(
            "--require",
            help="Extra STL requirement (ticks as time unit), repeatable (default: none: the "
            "space's requirements only).",
        ),
    ] = None,
    option: Annotated[
        list[str] | None,
        typer.Option(
            "--option",
            help="Method option key=value, repeatable (batch=8, level_size=200, quantile=0.1; "
            "default: none: the method's defaults).",
        ),
    ] = None,
    engine: Annotated[str, typer.Option(help="STL engine: auto, numpy or rtamt.")] = "auto",
    workers: Annotated[int | None, typer.Option(help=workers_help())] = None,
    backend: Annotated[str, typer.Option(help="local (process pool) or ray.")] = "local",
    ray_address: Annotated[
        str | None, typer.Option(help="Ray address (default $RAY_ADDRESS, else local).")
    ] = None,
    resume: Annotated[bool, typer.Option(help="Finish an interrupted campaign in --out.")] = False,
    retry_errors: Annotated[bool, typer.Option("--retry-errors", help=RETRY_ERRORS_HELP)] = False,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the summary as one JSON object.")
    ] = False,
    progress: Annotated[bool, typer.Option(help="Show a progress bar.")] = True,
    sut_cmd: SutCmdOption = None,
    sut_endpoint: SutEndpointOption = None,
    sut_deadline: SutDeadlineOption = 1.0,
    sut_connect_timeout: SutConnectOption = 10.0,
    sut_spin_us: SutSpinOption = SUT_SPIN_US,
    sut_start_timeout: SutStartOption = 30.0,
    fail_on_fault: FailOnFaultOption = False,
    terrain_file: Annotated[
        Path | None, typer.Option("--terrain-file", help=TERRAIN_FILE_HELP)
    ] = None,
    bbox: Annotated[str | None, typer.Option("--bbox", help=BBOX_HELP)] = None,
    bbox_crs: Annotated[str, typer.Option("--bbox-crs", help=BBOX_CRS_HELP)] = "lonlat",
    soil_climate: str | None = soil_opt.CLIMATE,
    soil_file: Path | None = soil_opt.FILE,
    soil_lookup: Path | None = soil_opt.LOOKUP,
    soil_texture: str | None = soil_opt.TEXTURE,
    soil_table: Path | None = soil_opt.TABLE,
    soil_rain: str | None = soil_opt.RAIN,
) -> None:
    """Run a campaign: sample the space, run the episodes, score the STL requirements.

    With a --soil-* option every case runs on that soil layer (docs/soil.md); a space that
    searches the same soil field is refused (the option would lose to the sampled value).
    """
    from pydantic import ValidationError

    from mjtestbed.campaigns.campaign import CampaignSettings
    from mjtestbed.campaigns.space import resolve_space_path
    from mjtestbed.icd import format_validation_error
    from mjtestbed.sut.remote import close_worker_suts

    if backend not in ("local", "ray"):
        raise ConfigError(f"--backend={backend!r} is not one of local, ray")
    if physics is not None and physics not in ("mujoco", "kinematic", "warp"):
        raise ConfigError(f"--physics={physics!r} is not one of mujoco, kinematic, warp")
    if device is not None:
        from mjtestbed.physics.warp_device import select_device

        select_device(device)
    if workers is not None and workers < 1:
        raise ConfigError(f"--workers={workers} is below 1")
    check_retry(retry_errors, resume)
    link = sut_link_of(
        sut_cmd, sut_endpoint, sut_deadline, sut_connect_timeout, sut_spin_us, sut=sut,
        start_timeout_s=sut_start_timeout,
    )  # fmt: skip
    fixed = ao_overrides(ao_terrain(terrain_file, bbox, bbox_crs))
    soil = (soil_climate, soil_file, soil_lookup, soil_texture, soil_table, soil_rain)
    fixed.update(soil_opt.soil_overrides(*soil))
    try:
        settings = CampaignSettings(
            method=method,
            budget=budget,
            seed=seed,
            sut=sut,
            physics=physics,
            require=tuple(require or ()),
            engine=engine,
            method_options=parse_set(option or []),
            sut_link=link.to_dict() if link is not None else None,
        )
    except ValidationError as exc:
        raise ConfigError(f"campaign options: {format_validation_error(exc)}") from None
    out_dir = out if out is not None else Path("out") / "campaigns" / resolve_space_path(space).stem
    hold_output_folder(out_dir, f"campaign {resolve_space_path(space).stem}")
    try:
        with saved_on_interrupt(out_dir, "episodes"):
            summary = _run_campaign(
                space,
                fixed,
                soil_opt.fixed_soil_keys(*soil),
                settings,
                out_dir,
                resume=resume,
                retry_errors=retry_errors,
                workers=workers,
                backend=backend,
                ray_address=ray_address,
                progress=progress and not as_json,
            )
    finally:
        close_worker_suts()  # the external SUT this process launched for --workers 1
    if as_json:
        keys = ("evaluations", "violations", "min_robustness", "p_violation")
        ordered = {k: summary[k] for k in keys}
        ordered.update({k: v for k, v in summary.items() if k not in ordered})
        sys.stdout.write(json.dumps(ordered) + "\n")
        exit_if_errors(summary["error_rows"], out_dir, "case")
        exit_on_sut_faults(["SUT_FAULT"] * summary["sut_faults"], fail_on_fault)
        return
    p = summary["p_violation"]
    con = Console()
    con.print(
        f"{summary['evaluations']} evaluations, {summary['violations']} violation(s), lowest "
        f"robustness {summary['min_robustness']}"
    )
    if p["estimate"] is not None:
        con.print(
            f"P(violation) = {p['estimate']:.4g}  95% CI [{p['ci_low']:.4g}, {p['ci_high']:.4g}]"
        )
    elif p["ci_high"] is not None:
        con.print(f"P(violation): no estimate; below {p['ci_high']:.4g} (95 % upper bound)")
    if p.get("warning"):
        _err.print(f"[yellow]warning:[/] {p['warning']}", highlight=False)
    for mode, n in summary["modes"].items():
        con.print(f"  {n:5d}  {mode}")
    con.print(f"report: {out_dir / 'report.md'}")
    exit_if_errors(summary["error_rows"], out_dir, "case")
    exit_on_sut_faults(["SUT_FAULT"] * summary["sut_faults"], fail_on_fault)


def _run_campaign(
    space: str, fixed: dict, fixed_keys: list[str], settings, out_dir: Path, **run_options
):
    """``run_campaign``, with the command line's terrain and soil as fixed overrides of every
    case (``fixed_keys``: the soil fields the options set, refused when the space searches
    one)."""
    from mjtestbed.campaigns.campaign import run_campaign

    if not fixed:
        return run_campaign(space, settings, out_dir, **run_options)
    return campaign_with(space, fixed, settings, out_dir, fixed_keys=fixed_keys).run(**run_options)


def ao_overrides(ao: dict | None) -> dict:
    """The dotted-key overrides that put every case on the AO of ``ao_terrain`` (``{}``: none)."""
    if ao is None:
        return {}
    out = {"terrain.preset": None, "terrain.procedural": None, "terrain.size": None}
    out.update({f"terrain.{k}": v for k, v in ao.items()})
    return out


def campaign_with(space: str, fixed: dict, settings, out_dir: Path, *, fixed_keys: list[str] = ()):
    """The :class:`Campaign` of a space with ``fixed`` dotted-key overrides on every case.

    Raises:
        ConfigError: the space searches a key of ``fixed_keys``.
    """
    from mjtestbed.campaigns.campaign import Campaign
    from mjtestbed.campaigns.space import load_space

    loaded, path = load_space(space)
    searched = [p.key for p in loaded.parameters if p.key in fixed_keys]
    if searched:
        flag = "--soil-rain" if searched[0].startswith("terrain.soil.rain") else "--soil-*"
        raise ConfigError(
            f"{flag}: the space {loaded.name!r} searches {searched[0]} itself; drop the option "
            "or use a space that does not search it"
        )
    loaded = loaded.model_copy(update={"overrides": {**loaded.overrides, **fixed}})
    return Campaign(loaded, path, settings, out_dir)


def register(root: typer.Typer) -> None:
    """Attach ``campaign`` to the root app."""
    root.add_typer(app, name="campaign")
