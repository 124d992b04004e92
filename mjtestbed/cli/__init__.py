"""The ``mjtestbed`` command: one Typer app with a sub-app or command per area."""

from __future__ import annotations

import logging
import sys

import typer
from rich.console import Console

from mjtestbed.errors import TestbedError

app = typer.Typer(
    name="mjtestbed",
    help="MuJoCo-backed physics testbed for autonomous ground vehicles and logistics planners.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

_stderr = Console(stderr=True, soft_wrap=True)


@app.callback()
def _root(
    verbose: bool = typer.Option(False, "--verbose", "-v", help="Log diagnostics to stderr."),
) -> None:
    logging.basicConfig(
        level=logging.INFO if verbose else logging.WARNING, format="%(name)s: %(message)s"
    )


def _register() -> None:
    """Attach each area's commands; every module owns its own sub-app."""
    # Each area adds exactly one line here, in this order.
    from mjtestbed.cli import terrain as terrain_cli

    app.add_typer(terrain_cli.app, name="terrain")
    from mjtestbed.cli import experiment as experiment_cli

    app.add_typer(experiment_cli.app, name="experiment")
    from mjtestbed.cli import inject as inject_cli

    app.command(name="inject")(inject_cli.inject)
    from mjtestbed.cli import icd as icd_cli

    icd_cli.register(app)  # `mjtestbed icd ...` and `mjtestbed listen`
    from mjtestbed.cli import episode as episode_cli

    episode_cli.register(app)  # `mjtestbed episode run`, `mjtestbed replay`, `mjtestbed sil`
    from mjtestbed.cli import vehicle as vehicle_cli

    vehicle_cli.register(app)  # `mjtestbed vehicle climb|gradeability`, `mjtestbed scene export`
    from mjtestbed.cli import twin as twin_cli

    app.command(name="twin")(twin_cli.twin)


_register()


def main() -> None:
    """Console-script entry point: known errors print one clear line and exit 2."""
    try:
        app()
    except TestbedError as exc:
        _stderr.print(f"[bold red]error:[/] {exc}", highlight=False)
        sys.exit(2)
