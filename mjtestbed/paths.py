"""Locate the data folders shipped with mjtestbed (terrain presets, models, experiments, bridge)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

_REPO_ROOT = Path(__file__).resolve().parent.parent


def data_dir(name: str) -> Path:
    """Return the folder of a shipped data set.

    Args:
        name: one of ``terrain``, ``models``, ``experiments``, ``bridge``.

    Returns:
        The folder in a source checkout (``<repo>/<name>``) when it exists, otherwise the copy
        installed as ``mjtestbed.shipped.<name>``.
    """
    checkout = _REPO_ROOT / name
    if checkout.is_dir() and (_REPO_ROOT / "pyproject.toml").is_file():
        return checkout
    return Path(str(resources.files(f"mjtestbed.shipped.{name}")))
