"""``mjtestbed sil``: a real-time software-in-the-loop session (physics telemetry over UDP)."""

from __future__ import annotations

import json
import signal
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.console import Console
from rich.table import Table

from mjtestbed.cli.replay import GrpcPort, ViewerBind, WebPort

if TYPE_CHECKING:
    from mjtestbed.recording.viewer import ViewerProcess


def sil(
    config: Annotated[
        Path | None, typer.Option(help="Episode TOML (default: experiments/supply_run.toml).")
    ] = None,
    seed: Annotated[int, typer.Option(min=0, help="Scenario seed.")] = 0,
    rate: Annotated[float, typer.Option(help="Tick and manifest rate, Hz (1-1000).")] = 60.0,
    duration: Annotated[
        float | None, typer.Option(help="Stop after this many seconds (default: until Ctrl-C).")
    ] = None,
    entities: Annotated[
        int | None,
        typer.Option(
            min=1,
            help="Convoy size: 1 physical lead + N-1 kinematic followers (default: the config's).",
        ),
    ] = None,
    physical: Annotated[
        int | None,
        typer.Option(
            min=0, help="How many followers are physical vehicles in the runner (default: 0)."
        ),
    ] = None,
    manifest_to: Annotated[
        list[str] | None,
        typer.Option(help="Manifest target HOST:PORT, repeatable (default 127.0.0.1:3000)."),
    ] = None,
    telemetry_port: Annotated[
        int, typer.Option(help="UDP port the kernel receives physics telemetry on (0 = any).")
    ] = 3001,
    command_port: Annotated[
        int, typer.Option(help="UDP port the kernel receives external SUT commands on (0 = any).")
    ] = 3002,
    events: Annotated[
        str | None,
        typer.Option(
            help="ZeroMQ endpoint of an event injector, tcp://host:port (default: none: no events)."
        ),
    ] = None,
    physics: Annotated[
        str,
        typer.Option(
            help="Runner engine: mujoco, kinematic, or external (no runner: an Unreal Chaos "
            "client sends the telemetry; until it does, the spawn manifest is repeated)."
        ),
    ] = "mujoco",
    runner_command_to: Annotated[
        str | None,
        typer.Option(
            help="physics=external: HOST:PORT to send drive commands to (default: none: no "
            "commands are sent)."
        ),
    ] = None,
    sut: Annotated[
        str | None,
        typer.Option(
            help="Built-in SUT for the lead, external commands override (default: the config's)."
        ),
    ] = None,
    dis_to: Annotated[
        list[str] | None,
        typer.Option(
            help="DIS: send Entity State PDUs to HOST:PORT (repeatable; broadcast ok; default: "
            "none)."
        ),
    ] = None,
    dis_listen: Annotated[
        str | None,
        typer.Option(help="DIS: receive the exercise's PDUs on HOST:PORT (default: none)."),
    ] = None,
    dis_exercise: Annotated[int | None, typer.Option(help="DIS exercise id (default 1).")] = None,
    dis_site: Annotated[int | None, typer.Option(help="DIS site id (default 1).")] = None,
    dis_app: Annotated[int | None, typer.Option(help="DIS application id (default 1).")] = None,
    dis_config: Annotated[
        Path | None,
        typer.Option(
            help="DIS settings TOML (thresholds, entity types; see docs/dis.md; default: none: "
            "the built-in settings)."
        ),
    ] = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the statistics as one JSON object.")
    ] = False,
    rerun: Annotated[
        str | None,
        typer.Option(
            metavar="native|web",
            help="Stream the session to a rerun viewer: native (a window; the command ends when "
            "it is closed) or web (serves the web viewer and prints the URL to open; default: "
            "none: no viewer).",
        ),
    ] = None,
    viewer_bind: ViewerBind = "127.0.0.1",
    web_port: WebPort = 0,
    grpc_port: GrpcPort = 0,
) -> None:
    """Run the kernel in real time: physics telemetry in on UDP, manifests out, events in."""
    from mjtestbed.errors import ConfigError, TestbedError
    from mjtestbed.kernel import load_config
    from mjtestbed.sil.session import SilSession

    if rerun not in (None, "native", "web"):
        raise ConfigError(f"--rerun {rerun}: must be native or web")

    cfg = load_config(config)
    n = cfg.entities if entities is None else entities
    n_phys = cfg.physical_followers if physical is None else physical
    if n_phys > n - 1:
        raise ConfigError(
            f"--physical {n_phys} is more than the {n - 1} follower(s) of --entities {n} "
            f"(the convoy is 1 lead + {n - 1} followers): raise --entities or lower --physical"
        )
    dis = None
    dis_options = {
        "--dis-exercise": dis_exercise,
        "--dis-site": dis_site,
        "--dis-app": dis_app,
        "--dis-config": dis_config,
    }
    if not (dis_to or dis_listen) and any(v is not None for v in dis_options.values()):
        given = ", ".join(k for k, v in dis_options.items() if v is not None)
        raise ConfigError(f"{given} need --dis-to or --dis-listen (the DIS bridge is off)")
    if dis_to or dis_listen:
        from mjtestbed.transport.dis import load_dis_settings
        from mjtestbed.transport.udp import parse_target

        def target(flag: str, text: str) -> tuple[str, int]:
            try:
                return parse_target(text)
            except TestbedError as exc:
                raise ConfigError(f"{flag} {text}: {exc}") from None

        if dis_listen is not None:
            target("--dis-listen", dis_listen)
        manifest_targets = {target("--manifest-to", t) for t in manifest_to or ["127.0.0.1:3000"]}
        for t in dis_to or ():
            if target("--dis-to", t) in manifest_targets:
                raise ConfigError(
                    f"--dis-to {t} is also a --manifest-to target: binary DIS PDUs would reach "
                    "the manifest listener; give DIS another port"
                )

        dis = load_dis_settings(
            dis_config, exercise=dis_exercise, site=dis_site, application=dis_app
        )
    session = SilSession(
        cfg,
        seed,
        rate_hz=rate,
        duration_s=duration,
        entities=entities,
        physical_followers=physical,
        manifest_to=manifest_to or ["127.0.0.1:3000"],
        telemetry_port=telemetry_port,
        command_port=command_port,
        events=events,
        physics=physics,
        runner_command_to=runner_command_to,
        sut=sut,
        dis=dis,
        dis_to=dis_to or (),
        dis_listen=dis_listen,
    )
    # The viewer starts once every option was checked (a refused option leaves nothing behind);
    # it is this command's child and dies with it.
    viewer = None
    if rerun == "web":
        from mjtestbed.recording.viewer import start_web_viewer

        viewer = start_web_viewer(bind=viewer_bind, web_port=web_port, grpc_port=grpc_port)
        # on stderr: stdout carries the --json object alone
        Console(stderr=True, soft_wrap=True).print(f"web viewer: {viewer.web_url}", highlight=False)
    elif rerun == "native":
        from mjtestbed.recording.viewer import start_native_viewer

        viewer = start_native_viewer(grpc_port=grpc_port)
    if viewer is not None:
        session.rerun_url = viewer.grpc_url
    signal.signal(signal.SIGINT, session.stop)
    signal.signal(signal.SIGTERM, session.stop)
    try:
        stats = session.run().as_dict()
        if as_json:
            sys.stdout.write(json.dumps(stats) + "\n")
            sys.stdout.flush()
        else:
            table = Table(title="SIL session", show_header=False)
            for key, value in stats.items():
                table.add_row(key, f"{value:.2f}" if isinstance(value, float) else str(value))
            Console().print(table)
        if rerun == "native":
            _wait_for_window(viewer)
    finally:
        if viewer is not None:
            viewer.close()  # the web viewer stops with the session: an open page keeps the data


def _wait_for_window(viewer: ViewerProcess) -> None:
    """Keep the native viewer open after the session until its window is closed (or Ctrl-C)."""
    Console(stderr=True).print(
        "the session is over; close the viewer window (or press Ctrl-C) to exit", highlight=False
    )
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        viewer.wait()
    except KeyboardInterrupt:
        pass
