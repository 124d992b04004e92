"""The ``mjtestbed`` command: one Typer app with a sub-app or command per area."""

from __future__ import annotations

import logging
import sys

import typer
from rich.console import Console
from rich.markup import escape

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
    """Attach each area's commands; every area module owns its own commands."""
    from mjtestbed.cli import dis as dis_cli
    from mjtestbed.cli import episode as episode_cli
    from mjtestbed.cli import experiment as experiment_cli
    from mjtestbed.cli import icd as icd_cli
    from mjtestbed.cli import inject as inject_cli
    from mjtestbed.cli import terrain as terrain_cli
    from mjtestbed.cli import twin as twin_cli
    from mjtestbed.cli import validate as validate_cli
    from mjtestbed.cli import vehicle as vehicle_cli

    app.add_typer(terrain_cli.app, name="terrain")
    vehicle_cli.register(app)  # `vehicle climb|gradeability`, `scene export`
    icd_cli.register(app)  # `icd ...`, `listen`
    app.command(name="inject")(inject_cli.inject)
    episode_cli.register(app)  # `episode run`, `replay`, `sil`
    app.command(name="twin")(twin_cli.twin)
    app.add_typer(experiment_cli.app, name="experiment")
    __import__("mjtestbed.cli.campaign", fromlist=["register"]).register(app)  # `campaign run`
    app.add_typer(dis_cli.app, name="dis")  # `dis listen`
    validate_cli.register(app)  # `validate consistency`


_register()


def main() -> None:
    """Console-script entry point: known errors print one clear line and exit 2."""
    try:
        app()
    except TestbedError as exc:
        # escape: messages quote values like "[w, x, y, z]" that Rich would eat as markup tags
        _stderr.print(f"[bold red]error:[/] {escape(str(exc))}", highlight=False)
        sys.exit(2)
