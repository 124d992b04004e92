"""``mjtestbed terrain``: generate, analyze and sample terrain."""

import typer

app = typer.Typer(help="Generate, analyze and sample terrain.", no_args_is_help=True)
