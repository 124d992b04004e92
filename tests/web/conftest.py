"""Fixtures of the web and live viewing tests: one short recording, rerun's dirs in a temp dir."""

from __future__ import annotations

import os

import pytest

from mjtestbed.kernel import load_config, run_episode


@pytest.fixture(scope="session")
def rerun_env(tmp_path_factory) -> dict[str, str]:
    """The environment for rerun and mjtestbed subprocesses: rerun's config and data in a temp
    dir (its CLI writes there), no display (the native viewer must not open), MuJoCo headless."""
    home = tmp_path_factory.mktemp("rerun-home")
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    for var in ("XDG_CONFIG_HOME", "XDG_DATA_HOME", "XDG_CACHE_HOME"):
        env[var] = str(home / var.lower())
    env["MUJOCO_GL"] = "disable"
    return env


@pytest.fixture(scope="session")
def short_rrd(tmp_path_factory, rerun_env):
    """A 150-tick kinematic supply run recorded to a ``.rrd`` file (with its default blueprint):
    long enough for its trail to show in the 3-D view (about 60 m of the 100 m route)."""
    path = tmp_path_factory.mktemp("web") / "short.rrd"
    cfg = load_config(None).override({"backend": "kinematic", "mission.max_ticks": 150})
    with pytest.MonkeyPatch.context() as mp:
        for var in ("XDG_CONFIG_HOME", "XDG_DATA_HOME", "XDG_CACHE_HOME"):
            mp.setenv(var, rerun_env[var])
        run_episode(cfg, 3, record=path)
    return path
