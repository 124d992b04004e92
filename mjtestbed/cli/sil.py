"""``mjtestbed sil``: a real-time software-in-the-loop session (placeholder until it lands)."""

import typer


def sil() -> None:
    """Run the kernel in real time against UDP physics telemetry."""
    raise typer.Exit(1)
