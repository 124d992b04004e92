"""The ``mjtestbed`` command: one Typer app with a sub-app or command per area."""

from __future__ import annotations

import logging
import os
import signal
import sys
from typing import Any

import typer
from rich.console import Console
from rich.markup import escape

from mjtestbed import __version__
from mjtestbed.errors import ResourceError, TestbedError

if os.environ.get("NO_COLOR"):
    # no-color.org asks for plain text. Rich drops only the colours for NO_COLOR and keeps bold,
    # dim and italic (a table's title); a dumb terminal gets no escape codes at all. Set before
    # any console of the command is made (the area modules make theirs when imported).
    os.environ["TERM"] = "dumb"


def _plain_flags(command: typer.core.TyperCommand | typer.core.TyperGroup) -> None:
    """Show flags without a value type in help (``--json``, not ``--json <bool>``)."""
    for param in [*command.params, command.get_help_option(typer.Context(command))]:
        if getattr(param, "is_flag", False):
            param.metavar = ""  # Typer shows the metavar, when set, in place of the type
    for sub in getattr(command, "commands", {}).values():
        _plain_flags(sub)


class _Root(typer.core.TyperGroup):
    """The root command: run with every subcommand (and Typer's own options) attached, it
    tidies their help first."""

    def main(self, *args: Any, **kwargs: Any) -> Any:
        _plain_flags(self)
        return super().main(*args, **kwargs)


app = typer.Typer(
    cls=_Root,
    name="mjtestbed",
    help="MuJoCo-backed physics testbed for autonomous ground vehicles and logistics planners.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)

_stderr = Console(stderr=True, soft_wrap=True)


def _print_version(value: bool) -> None:
    if value:
        sys.stdout.write(f"mjtestbed {__version__}\n")
        raise typer.Exit()


@app.callback()
def _root(
    verbose: bool = typer.Option(False, "--verbose", "-v", help="Log diagnostics to stderr."),
    version: bool = typer.Option(
        False,
        "--version",
        callback=_print_version,
        is_eager=True,
        help="Print the version and exit.",
    ),
) -> None:
    logging.basicConfig(
        level=logging.INFO if verbose else logging.WARNING, format="%(name)s: %(message)s"
    )


def _register() -> None:
    """Attach each area's commands; every area module owns its own commands."""
    from mjtestbed.cli import dis as dis_cli
    from mjtestbed.cli import episode as episode_cli
    from mjtestbed.cli import experiment as experiment_cli
    from mjtestbed.cli import export as export_cli
    from mjtestbed.cli import icd as icd_cli
    from mjtestbed.cli import inject as inject_cli
    from mjtestbed.cli import scene as scene_cli
    from mjtestbed.cli import terrain as terrain_cli
    from mjtestbed.cli import twin as twin_cli
    from mjtestbed.cli import validate as validate_cli
    from mjtestbed.cli import vehicle as vehicle_cli

    app.add_typer(terrain_cli.app, name="terrain")
    vehicle_cli.register(app)  # `vehicle climb|gradeability|characterize`
    app.add_typer(scene_cli.app, name="scene")  # `scene export`
    icd_cli.register(app)  # `icd ...`, `listen`
    app.command(name="inject", epilog="Example: mjtestbed inject --seed 4 --duration 30 --dry-run")(
        inject_cli.inject
    )
    episode_cli.register(app)  # `episode run`, `replay`, `sil`
    app.command(
        name="twin",
        epilog="Example: mjtestbed twin --config experiments/supply_run.toml --max-ticks 200 "
        "--every 20 --out out/twin",
    )(twin_cli.twin)
    app.add_typer(experiment_cli.app, name="experiment")
    __import__("mjtestbed.cli.campaign", fromlist=["register"]).register(app)  # `campaign run`
    app.add_typer(dis_cli.app, name="dis")  # `dis listen`
    validate_cli.register(app)  # `validate consistency`
    app.add_typer(export_cli.app, name="export")  # `export ros2bag`


_register()


def _terminate(signum: int, frame: object) -> None:
    # SIGTERM (a scheduler, `kill`) takes the same road as Ctrl-C: finished work is saved,
    # children are stopped; main() then exits 143 instead of 130.
    global _terminated
    _terminated = True
    raise KeyboardInterrupt


_terminated = False


def main() -> None:
    """Console-script entry point: known errors print one clear line and exit with their code.

    Exit statuses are listed in :data:`mjtestbed.runtime.resources.EXIT_CODES` (2: invalid
    input; 69-74: a resource fault; 130/143: interrupted by SIGINT/SIGTERM, finished episodes kept).
    """
    from mjtestbed.runtime.resources import EXIT_INTERRUPTED, EXIT_TERMINATED, resource_error

    signal.signal(signal.SIGTERM, _terminate)
    try:
        app()
    except SystemExit:
        if _terminated:
            sys.exit(EXIT_TERMINATED)
        raise
    except KeyboardInterrupt:
        sys.exit(EXIT_TERMINATED if _terminated else EXIT_INTERRUPTED)
    except TestbedError as exc:
        # A testbed error raised over a resource fault (a bind that found its port taken) takes
        # the resource's exit status and advice.
        err = None if isinstance(exc, ResourceError) else resource_error(exc)
        _fail(err or exc, (err or exc).exit_code)
    except OSError as exc:  # a resource fault nobody caught closer to its cause
        err = resource_error(exc)
        if err is None:
            raise
        _fail(err, err.exit_code)


def _fail(exc: Exception, code: int) -> None:
    # escape: messages quote values like "[w, x, y, z]" that Rich would eat as markup tags
    _stderr.print(f"[bold red]error:[/] {escape(str(exc))}", highlight=False)
    sys.exit(code)
