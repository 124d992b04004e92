"""The shipped default files of the logistics subsystem (``mjtestbed/logistics/data/``)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

__all__ = ["shipped_path"]


def shipped_path(name: str) -> Path:
    """Path of a shipped default file in ``mjtestbed/logistics/data/``."""
    return Path(str(resources.files("mjtestbed.logistics").joinpath("data", name)))
