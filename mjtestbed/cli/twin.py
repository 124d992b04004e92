"""``mjtestbed twin``: headless 2-D digital twin frames of a recording, a stream or a run."""

from __future__ import annotations

import json
import signal
import sys
from pathlib import Path
from types import FrameType
from typing import Annotated, Any

import typer
from rich.console import Console

from mjtestbed.cli.options import (
    DEPRECATED_BACKEND_HELP,
    PRESET_SIZE_HELP,
    SET_HELP,
    parse_set,
    physics_flag,
)
from mjtestbed.errors import ConfigError
from mjtestbed.runtime.resources import prepare_output


def twin(
    source: Annotated[
        Path | None,
        typer.Argument(help="A recorded episode (.rrd) or a JSONL file of manifests (one a line)."),
    ] = None,
    out: Annotated[Path, typer.Option("--out", help="Folder for the PNG frames.")] = Path(
        "out/twin"
    ),
    every: Annotated[int, typer.Option(min=1, help="Draw one frame every N manifests.")] = 1,
    listen: Annotated[
        int | None,
        typer.Option(
            min=0,
            max=65535,
            help="Render the live UDP manifest stream on this port (default: none).",
        ),
    ] = None,
    host: Annotated[str, typer.Option(help="Address to bind with --listen.")] = "127.0.0.1",
    duration: Annotated[
        float | None,
        typer.Option(
            min=0.0, help="With --listen: stop after this many seconds (default: no limit)."
        ),
    ] = None,
    idle_timeout: Annotated[
        float,
        typer.Option(min=0.0, help="With --listen: stop this long after the last datagram, s."),
    ] = 2.0,
    max_manifests: Annotated[
        int | None,
        typer.Option(
            min=1, help="With --listen: stop after this many manifests (default: no limit)."
        ),
    ] = None,
    config: Annotated[
        Path | None,
        typer.Option(help="Run this episode config with the kernel and render it (default: none)."),
    ] = None,
    seed: Annotated[int, typer.Option(min=0, help="Episode seed with --config.")] = 0,
    physics: Annotated[
        str | None,
        typer.Option(
            help="Physics with --config: kinematic (fast) or mujoco (default: kinematic)."
        ),
    ] = None,
    backend: Annotated[
        str | None, typer.Option("--backend", hidden=True, help=DEPRECATED_BACKEND_HELP)
    ] = None,
    max_ticks: Annotated[
        int | None,
        typer.Option(
            min=1,
            help="With --config: cap the episode length, ticks (default: the config's "
            "mission.max_ticks).",
        ),
    ] = None,
    set_: Annotated[
        list[str] | None,
        typer.Option("--set", help="With --config: " + SET_HELP),
    ] = None,
    preset: Annotated[
        str | None,
        typer.Option(
            help="Terrain preset for the background of a stream or JSONL (default: none: a grey "
            "map; a .rrd and --config bring their own terrain)."
        ),
    ] = None,
    terrain_seed: Annotated[int, typer.Option(min=0, help="Seed of --preset.")] = 0,
    size: Annotated[int | None, typer.Option(min=8, help=PRESET_SIZE_HELP)] = None,
    heightmap: Annotated[
        Path | None,
        typer.Option(
            help="Heightmap file for the background, PNG+JSON, npy, tif (default: none, as for "
            "--preset)."
        ),
    ] = None,
    sensor_height: Annotated[
        float, typer.Option(min=0.0, help="SUT sensor height above ground, m.")
    ] = 2.0,
    target_height: Annotated[
        float, typer.Option(min=0.0, help="Height above ground that must be seen, m.")
    ] = 1.0,
    sensor_range: Annotated[
        float, typer.Option("--range", min=0.001, help="Sensor range, m (visibility caps it).")
    ] = 2000.0,
    sut_id: Annotated[str, typer.Option(help="Entity id of the SUT's vehicle.")] = "vehicle-0",
    max_px: Annotated[int, typer.Option(min=64, max=8192, help="Map size, pixels.")] = 768,
    gif: Annotated[bool, typer.Option(help="Also write an animated twin.gif.")] = False,
    strict: Annotated[bool, typer.Option(help="Exit 1 when any manifest was invalid.")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print the report as JSON.")] = False,
) -> None:
    """Render PNG frames of an episode: what the SUT sees, over the terrain.

    Each frame shows the terrain, entities, trajectories, fuel, status, threat, and the SUT's
    viewshed with the entities it sees. Every manifest is validated against the ICD; invalid
    ones are reported (count and reasons) and never drawn.
    """
    from mjtestbed import twin as tw
    from mjtestbed.sensing import SensorParams

    given = [
        n
        for n, v in (("SOURCE", source), ("--listen", listen), ("--config", config))
        if v is not None
    ]
    if len(given) != 1:
        raise ConfigError(
            "give exactly one of SOURCE (.rrd/.jsonl), --listen PORT, --config FILE; "
            f"got {given or 'none'}"
        )
    if preset is not None and heightmap is not None:
        raise ConfigError("give at most one of --preset and --heightmap")
    sensor = SensorParams(
        sensor_height_m=sensor_height, target_height_m=target_height, max_range_m=sensor_range
    )
    prepare_output(out, flag="--out", folder=True)
    terrain = None
    if heightmap is not None:
        terrain = tw.TwinTerrain.from_file(heightmap)
    elif preset is not None:
        terrain = tw.TwinTerrain.from_preset(preset, seed=terrain_seed, size=size)
    common: dict[str, Any] = dict(every=every, gif=gif, sensor=sensor, max_px=max_px, sut_id=sut_id)
    err = Console(stderr=True)
    if config is not None:
        report = tw.run_config(
            config,
            out,
            seed=seed,
            backend=physics_flag(physics, backend) or "kinematic",
            max_ticks=max_ticks,
            overrides=parse_set(set_ or []),
            **common,
        )
    elif listen is not None:
        stopping = {"flag": False}

        def _stop(signum: int, frame: FrameType | None) -> None:
            stopping["flag"] = True

        signal.signal(signal.SIGINT, _stop)
        signal.signal(signal.SIGTERM, _stop)
        renderer = tw.TwinRenderer(terrain, sensor=sensor, sut_id=sut_id, max_px=max_px)
        session = tw.TwinSession(renderer, out, every=every, gif=gif)

        def _ready(addr: tuple[str, int]) -> None:
            err.print(f"twin: listening on udp://{addr[0]}:{addr[1]}", highlight=False)

        report = tw.run_udp(
            session,
            host=host,
            port=listen,
            duration_s=duration,
            idle_timeout_s=idle_timeout,
            max_manifests=max_manifests,
            on_ready=_ready,
            stop=lambda: stopping["flag"],
        )
    else:
        source = Path(str(source))
        if source.suffix == ".rrd":
            texts = tw.manifests_from_rrd(source)
            if terrain is None:
                terrain = tw.terrain_from_rrd(source, tw.first_valid(texts))
        else:
            texts = list(tw.manifests_from_jsonl(source))
        report = tw.render_texts(texts, out, terrain, source=str(source), **common)
    summary = report.as_dict()
    if as_json:
        sys.stdout.write(json.dumps(summary) + "\n")
    else:
        con = Console()
        con.print(
            f"twin: {summary['valid']} valid manifests, {summary['invalid']} invalid, "
            f"{summary['frames']} frames in {out}"
            + (f", gif {summary['gif']}" if summary["gif"] else ""),
            highlight=False,
        )
        if summary["invalid"]:
            con.print(f"invalid by reason: {summary['invalid_by_reason']}", highlight=False)
            for ex in summary["invalid_examples"][:5]:
                con.print(f"  #{ex['index']} {ex['reason']}: {ex['message']}", highlight=False)
    if report.valid == 0:
        err.print("twin: no valid manifest was received; nothing drawn", highlight=False)
        raise typer.Exit(1)
    if strict and report.invalid_total:
        raise typer.Exit(1)
