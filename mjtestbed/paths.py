"""Locate the data folders shipped with mjtestbed (terrain presets, models, experiments, bridge)."""

from __future__ import annotations

from pathlib import Path

_PACKAGE_DIR = Path(__file__).resolve().parent
_REPO_ROOT = _PACKAGE_DIR.parent


def data_dir(name: str) -> Path:
    """Return the folder of a shipped data set.

    Args:
        name: one of ``terrain``, ``models``, ``experiments``, ``bridge``.

    Returns:
        The folder in a source checkout (``<repo>/<name>``) when it exists, otherwise the copy
        a wheel installs as ``mjtestbed/shipped/<name>``. The wheel's copy is a plain folder
        (no ``__init__.py``), so it is found by path rather than through importlib.resources,
        whose namespace-package paths do not convert to a usable ``Path``.
    """
    checkout = _REPO_ROOT / name
    if checkout.is_dir() and (_REPO_ROOT / "pyproject.toml").is_file():
        return checkout
    return _PACKAGE_DIR / "shipped" / name
