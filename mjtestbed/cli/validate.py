"""``mjtestbed validate``: audits of the testbed itself (is it ever the cause of a failure?)."""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from mjtestbed.cli import soil_options as soil_opts
from mjtestbed.cli.options import (
    RETRY_ERRORS_HELP,
    SET_HELP,
    check_retry,
    exit_if_errors,
    hold_output_folder,
    parse_set,
    saved_on_interrupt,
    workers_help,
)
from mjtestbed.errors import ConfigError

app = typer.Typer(help="Audit the testbed against its own physics.", no_args_is_help=True)
_err = Console(stderr=True, soft_wrap=True)

_FAILURE_FIELDS = (
    "seed",
    "tick",
    "cause",
    "x_m",
    "y_m",
    "cls",
    "slope_deg",
    "footprint_slope_deg",
    "heading_from_fall_line_deg",
    "roll_deg",
    "pitch_deg",
    "slip",
    "route_progress",
)


def register(root: typer.Typer) -> None:
    """Attach ``mjtestbed validate ...`` to the root app."""
    root.add_typer(app, name="validate")


_STATE_NAMES = {"dry": 0.0, "saturated": 1.0}


def parse_states(text: str) -> list[float]:
    """``--soil-states``: comma-separated wetness values in [0, 1] or ``dry``/``saturated``.

    Raises:
        ConfigError: an empty list, a value that is neither, or a state given twice.
    """
    out: list[float] = []
    for part in (p.strip() for p in text.split(",")):
        try:
            w = _STATE_NAMES[part] if part in _STATE_NAMES else float(part)
        except ValueError:
            w = float("nan")
        if not 0.0 <= w <= 1.0:
            raise ConfigError(
                f"--soil-states={text!r}: {part!r} is not a wetness in [0, 1] (or dry, saturated)"
            )
        if w in out:
            raise ConfigError(f"--soil-states={text!r}: {part!r} is given twice")
        out.append(w)
    return out


def _states_report(res: dict) -> list[str]:
    """Report lines of the per-state and per-soil breakdown (none without moisture states)."""
    if "by_state" not in res:
        return []
    lines = [
        "| state | wetness | runs | testbed failures | by cause | outcomes |",
        "|---|---|---|---|---|---|",
    ]
    for key, s in res["by_state"].items():
        causes = ", ".join(f"{k} {v}" for k, v in s["by_cause"].items() if v) or "-"
        outcomes = ", ".join(f"{k} {v}" for k, v in s["by_outcome"].items())
        lines.append(
            f"| {key} | {s['wetness']:g} | {s['runs']} | {s['testbed_failures']} | {causes} "
            f"| {outcomes} |"
        )
    lines += ["", "| state | soil | route cells | testbed failures |", "|---|---|---|---|"]
    for key, s in res["by_state"].items():
        for soil, row in s["by_soil"].items():
            lines.append(f"| {key} | {soil} | {row['route_cells']} | {row['failures']} |")
    return [*lines, ""]


def _report(res: dict, cfg_path: str, workers: int | None) -> str:
    by_cause = ", ".join(f"{k} {v}" for k, v in res["by_cause"].items())
    outcomes = ", ".join(f"{k} {v}" for k, v in res["by_outcome"].items())
    lines = [
        "# Consistency audit: does the physics traverse what the classes call traversable?\n",
        f"- episode config: `{cfg_path}`; planner `{res['sut']}`; root seed {res['seed']} "
        f"(episode seeds task_seed(seed, 20, i)); workers {workers or 'default'}",
        f"- mobility classifier: {res['mobility']}",
        f"- runs: {res['runs']} ({outcomes})",
        f"- **testbed failures: {res['testbed_failures']}** ({by_cause})\n",
    ]
    if res.get("skipped_draws"):
        lines.insert(
            -1,
            f"- skipped draws (no admissible start/goal pair; the run drew again from its own "
            f"stream, task_seed(run seed, k)): {res['skipped_draws']}; runs with no scenario "
            f"after every redraw: {res['skipped_runs']}",
        )
    if res.get("errors"):
        lines.insert(
            -1,
            f"- **{len(res['errors'])} run(s) raised (ERROR rows, left out; tracebacks in "
            "errors.log)**",
        )
    if "by_state" in res:
        lines.insert(3, f"- soil: {res['soil']}; moisture states {', '.join(res['by_state'])}")
    lines += _states_report(res)
    fields = _failure_fields(res)
    if res["failures"]:
        lines.append("| " + " | ".join(fields) + " |")
        lines.append("|" + "---|" * len(fields))
        for f in res["failures"]:
            lines.append("| " + " | ".join(str(f.get(k)) for k in fields) + " |")
    return "\n".join(lines) + "\n"


def _failure_fields(res: dict) -> tuple[str, ...]:
    """Columns of failures.csv: with moisture states, the state first and the soil type last."""
    return ("state", *_FAILURE_FIELDS, "soil") if "by_state" in res else _FAILURE_FIELDS


def _audit_setup(
    runs: int,
    seed: int,
    workers: int | None,
    config: Path | None,
    set_: list[str] | None,
    out: Path | None,
    default_out: str,
    command: str,
):
    """Check the counts, load the episode config with its ``--set`` overrides, make the output
    folder (``out/<default_out>`` unless given) and lock it for ``validate <command>``: the
    ``(config, folder)`` of a validation run.

    Raises:
        ConfigError: a count out of range, or a bad config or override.
    """
    from mjtestbed.kernel.config import load_config

    if runs < 1:
        raise ConfigError(f"--runs={runs} must be >= 1")
    if seed < 0:
        raise ConfigError(f"--seed={seed} is below 0")
    if workers is not None and workers < 1:
        raise ConfigError(f"--workers={workers} must be >= 1")
    cfg = load_config(config)
    updates = parse_set(set_ or [])
    if updates:
        cfg = cfg.override(updates)
    out_dir = Path(out) if out is not None else Path("out") / default_out
    hold_output_folder(out_dir, f"validate {command}")
    return cfg, out_dir


@app.command(epilog="Example: mjtestbed validate consistency --runs 2 --out out/validate")
def consistency(
    runs: Annotated[int, typer.Option("--runs", help="Supply-run routes to drive.")] = 200,
    seed: Annotated[
        int, typer.Option("--seed", help="Root seed (default 2027: held back from experiments).")
    ] = 2027,
    out: Annotated[
        Path | None, typer.Option("--out", help="Output folder (default out/validate).")
    ] = None,
    as_json: Annotated[
        bool,
        typer.Option(
            "--json",
            help='Print {"runs", "testbed_failures", "by_cause", ...} ("by_state" too on soil).',
        ),
    ] = False,
    config: Annotated[
        Path | None,
        typer.Option("--config", help="Episode TOML (default: experiments/supply_run.toml)."),
    ] = None,
    set_: Annotated[list[str] | None, typer.Option("--set", help=SET_HELP)] = None,
    sut: Annotated[
        str, typer.Option("--sut", help="Planner whose routes are driven: greedy or risk_aware.")
    ] = "greedy",
    workers: Annotated[int | None, typer.Option("--workers", help=workers_help())] = None,
    resume: Annotated[
        bool, typer.Option("--resume", help="Skip the runs already finished in --out.")
    ] = False,
    retry_errors: Annotated[bool, typer.Option("--retry-errors", help=RETRY_ERRORS_HELP)] = False,
    progress: Annotated[
        bool, typer.Option("--progress/--no-progress", help="Show a progress bar.")
    ] = True,
    soil_climate: str | None = soil_opts.CLIMATE,
    soil_file: Path | None = soil_opts.FILE,
    soil_lookup: Path | None = soil_opts.LOOKUP,
    soil_texture: str | None = soil_opts.TEXTURE,
    soil_table: Path | None = soil_opts.TABLE,
    soil_states: Annotated[
        str | None,
        typer.Option(
            "--soil-states",
            help="Moisture states to audit, the whole map at each wetness: comma-separated "
            "values in [0, 1] or dry, saturated (needs a soil layer; default with one: "
            "0,0.5,0.75,0.9,1).",
        ),
    ] = None,
) -> None:
    """Drive the MuJoCo vehicle along routes planned on the classes; count the stops.

    Every stop before the goal, on a route planned over cells the classes call traversable,
    is a testbed failure: written with its location, slope, heading from the fall line and
    cause (traction, side_slip, hull_contact, rollover, spawn) to failures.csv and report.md.
    Exit status 1 when any testbed failure was found, else 3 when a run raised (an ERROR row).
    With a soil layer (--soil-* or the config's terrain.soil table) the audit runs once per
    moisture state (--soil-states), each in --out/<state>/, and breaks the result down by
    state and USCS soil type.
    """
    from mjtestbed.experiments.consistency import (
        run_consistency,
        run_consistency_states,
        soil_moisture_states,
    )
    from mjtestbed.kernel.config import default_config_path

    check_retry(retry_errors, resume)
    states = None if soil_states is None else parse_states(soil_states)
    soil_set = soil_opts.soil_overrides(
        soil_climate, soil_file, soil_lookup, soil_texture, soil_table, None
    )
    cfg, out_dir = _audit_setup(runs, seed, workers, config, set_, out, "validate", "consistency")
    if soil_set:
        cfg = cfg.override(soil_set)
    soil = cfg.terrain.soil if cfg.terrain.soil is not None and cfg.terrain.soil.active else None
    if states is not None and soil is None:
        raise ConfigError(
            "--soil-states needs a soil layer: give --soil-climate (or another "
            "--soil-* option) or a terrain.soil table in --config"
        )
    kwargs = {
        "runs": runs,
        "seed": seed,
        "sut": sut,
        "resume": resume,
        "retry_errors": retry_errors,
        "workers": workers,
        "progress": progress and not as_json,
    }
    with saved_on_interrupt(out_dir, "runs"):
        if soil is None:
            res = run_consistency(cfg.model_dump(mode="json"), out_dir=out_dir, **kwargs)
            res.pop("episodes")
        else:
            res = run_consistency_states(
                cfg.model_dump(mode="json"),
                states if states is not None else soil_moisture_states(),
                out_dir=out_dir,
                **kwargs,
            )
            res["soil"] = soil.model_dump(mode="json", exclude_none=True)
    res["mobility"] = cfg.terrain.mobility.model_dump(mode="json")
    with (out_dir / "failures.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=_failure_fields(res), extrasaction="ignore")
        w.writeheader()
        w.writerows(res["failures"])
    (out_dir / "results.json").write_text(json.dumps(res, indent=2) + "\n")
    cfg_path = Path(config or default_config_path()).resolve()
    try:
        shown = str(cfg_path.relative_to(Path.cwd()))
    except ValueError:
        shown = str(cfg_path)
    (out_dir / "report.md").write_text(_report(res, shown, workers))
    if as_json:
        keys = ("runs", "testbed_failures", "by_cause", "by_outcome", "failures", "skipped_draws")
        keys += ("by_state",) if "by_state" in res else ()
        sys.stdout.write(json.dumps({k: res[k] for k in keys}, indent=2) + "\n")
    else:
        _err.print(f"wrote failures.csv, results.json, report.md to {out_dir}")
        sys.stdout.write((out_dir / "report.md").read_text())
    if res["testbed_failures"]:
        raise typer.Exit(1)
    per_state = Path(out_dir) / "<state>" / "errors.log" if "by_state" in res else None
    exit_if_errors(res["errors"], out_dir, "run", log=per_state)  # a state keeps its own log


_CALIBRATION_NOTE = (
    "the mobility table (models/tracked_vehicle/mobility.toml) is measured on tilted planes; "
    "its three corrections (side slope x0.8, yaw rate x0.8, speed reading x1.01, its "
    "[calibration] table) were fitted on validate twin --seed 2028 --runs 10 (40 pairs), "
    "never on Experiment B's root seed 2026"
)


@app.command(
    epilog="Example: mjtestbed validate twin --runs 2 --planners greedy --conditions permissive "
    "--out out/validate_twin"
)
def twin(
    runs: Annotated[
        int, typer.Option("--runs", help="Runs per planner and condition (paired seeds).")
    ] = 100,
    seed: Annotated[
        int, typer.Option("--seed", help="Root seed (default 2026: Experiment B's seeds).")
    ] = 2026,
    out: Annotated[
        Path | None, typer.Option("--out", help="Output folder (default out/validate_twin).")
    ] = None,
    as_json: Annotated[
        bool,
        typer.Option(
            "--json",
            help='Print {"runs", "outcome_agreement", "ticks_rel_err_median", '
            '"ticks_rel_err_p90", "fuel_abs_err_pp", "confusion"}.',
        ),
    ] = False,
    config: Annotated[
        Path | None,
        typer.Option("--config", help="Episode TOML (default: experiments/supply_run.toml)."),
    ] = None,
    set_: Annotated[list[str] | None, typer.Option("--set", help=SET_HELP)] = None,
    planners: Annotated[
        str, typer.Option("--planners", help="Comma-separated: greedy, risk_aware.")
    ] = "greedy,risk_aware",
    conditions: Annotated[
        str, typer.Option("--conditions", help="Comma-separated: permissive, contested.")
    ] = "permissive,contested",
    workers: Annotated[int | None, typer.Option("--workers", help=workers_help())] = None,
    resume: Annotated[
        bool, typer.Option("--resume", help="Skip the runs already finished in --out.")
    ] = False,
    retry_errors: Annotated[bool, typer.Option("--retry-errors", help=RETRY_ERRORS_HELP)] = False,
    progress: Annotated[
        bool, typer.Option("--progress/--no-progress", help="Show a progress bar.")
    ] = True,
) -> None:
    """Run paired seeds in MuJoCo and in the kinematic twin; compare outcomes, ticks, fuel, paths.

    Every (planner, condition, run) is one episode in each backend with the same seed. Writes
    results.json, pairs.csv, report.md and fig_twin.png to --out.
    """
    import shlex

    from mjtestbed.experiments.twin_validation import (
        PAIR_FIELDS,
        figures,
        json_summary,
        report_md,
        run_twin_validation,
    )

    plist = [p.strip() for p in planners.split(",") if p.strip()]
    clist = [c.strip() for c in conditions.split(",") if c.strip()]
    if not plist:
        raise ConfigError("--planners is empty; give greedy, risk_aware or both")
    if not clist:
        raise ConfigError("--conditions is empty; give permissive, contested or both")
    check_retry(retry_errors, resume)
    cfg, out_dir = _audit_setup(runs, seed, workers, config, set_, out, "validate_twin", "twin")
    with saved_on_interrupt(out_dir, "runs"):
        res = run_twin_validation(
            cfg.model_dump(mode="json"),
            runs=runs,
            seed=seed,
            planners=plist,
            conditions=clist,
            out_dir=out_dir,
            resume=resume,
            retry_errors=retry_errors,
            workers=workers,
            progress=progress and not as_json,
        )
    res["kinematic_model"] = cfg.vehicle.kinematic_model
    res["calibration"] = _CALIBRATION_NOTE
    with (out_dir / "pairs.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=PAIR_FIELDS, extrasaction="ignore")
        w.writeheader()
        w.writerows(res["pairs"])
    (out_dir / "results.json").write_text(json.dumps(res, indent=2) + "\n")
    command = "mjtestbed " + shlex.join(sys.argv[1:])
    (out_dir / "report.md").write_text(
        report_md(res, command=command, calibration=_CALIBRATION_NOTE)
    )
    figures(res, out_dir)
    if as_json:
        sys.stdout.write(json.dumps(json_summary(res)) + "\n")
    else:
        _err.print(f"wrote pairs.csv, results.json, report.md, fig_twin.png to {out_dir}")
        sys.stdout.write((out_dir / "report.md").read_text())
    exit_if_errors(res["errors"], out_dir)
