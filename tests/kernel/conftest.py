"""Fixtures of the kernel tests."""

from __future__ import annotations

import pytest

from mjtestbed.kernel.config import EpisodeConfig, load_config


@pytest.fixture
def base_config() -> EpisodeConfig:
    """The shipped supply-run config on the kinematic backend."""
    return load_config(None).override({"backend": "kinematic"})


@pytest.fixture
def rerun_home(tmp_path, monkeypatch):
    """Point rerun's CLI config and data dirs at a temp dir."""
    for var in ("XDG_CONFIG_HOME", "XDG_DATA_HOME", "XDG_CACHE_HOME"):
        monkeypatch.setenv(var, str(tmp_path / var.lower()))
    return tmp_path
