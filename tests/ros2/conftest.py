"""Recorded episodes shared by the ROS 2 tests (kinematic, three vehicles, a few seconds)."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import pytest

from mjtestbed.kernel import load_config, run_episode

TICKS = 30
GEO_ORIGIN = (47.25, 8.5, 400.0)  # lat, lon (deg), height of world z = 0 (m)


@dataclass
class Recorded:
    """A recording and what the kernel said while it ran (the reference the bag must match)."""

    path: Path
    manifests: list[dict]  # tick 0 (spawn) is not handed to on_tick: index 0 is tick 1
    commands: dict[int, tuple[float, float]]  # tick -> the first vehicle's (forward, yaw rate)
    unit_commands: dict[str, dict[int, tuple[float, float]]]  # every unit's, by entity id
    dt_s: float
    geo_origin: tuple[float, float, float] | None = None  # [terrain.geo] lat, lon, alt


def _record(path: Path, overrides: dict, config=None) -> Recorded:
    base = {"backend": "kinematic", "mission.max_ticks": TICKS}
    if config is None:
        base["entities"] = 3
    cfg = load_config(config).override({**base, **overrides})
    manifests, commands, units = [], {}, {}

    def on_tick(rec):
        manifests.append(json.loads(rec.manifest.to_json()))
        commands[rec.tick] = (rec.command.forward_mps, rec.command.yaw_rate_rps)
        for eid, c in rec.commands.items():
            units.setdefault(eid, {})[rec.tick] = (c.forward_mps, c.yaw_rate_rps)

    run_episode(cfg, 3, record=path, on_tick=on_tick)
    return Recorded(path, manifests, commands, units, cfg.dt_s)


@pytest.fixture(scope="session")
def rerun_env(tmp_path_factory) -> dict[str, str]:
    """An environment whose rerun CLI writes its config and data under a temp dir."""
    home = tmp_path_factory.mktemp("rerun_home")
    env = dict(os.environ)
    for var in ("XDG_CONFIG_HOME", "XDG_DATA_HOME", "XDG_CACHE_HOME"):
        env[var] = str(home / var.lower())
    env["MUJOCO_GL"] = "disable"
    return env


@pytest.fixture(scope="session")
def episode(tmp_path_factory) -> Recorded:
    """A recording on the default (not georeferenced) map."""
    return _record(tmp_path_factory.mktemp("ros2") / "ep.rrd", {})


@pytest.fixture(scope="session")
def geo_episode(tmp_path_factory) -> Recorded:
    """The same episode with the map placed on the Earth by ``[terrain.geo]``."""
    lat, lon, alt = GEO_ORIGIN
    geo = {"origin_lat_deg": lat, "origin_lon_deg": lon, "origin_alt_m": alt}
    rec = _record(tmp_path_factory.mktemp("ros2geo") / "geo.rrd", {"terrain.geo": geo})
    rec.geo_origin = GEO_ORIGIN
    return rec


@pytest.fixture(scope="session")
def fleet_episode(tmp_path_factory) -> Recorded:
    """The shipped mixed fleet (three independent units with their own planners)."""
    from mjtestbed.paths import data_dir

    config = data_dir("experiments") / "fleet_mixed.toml"
    return _record(tmp_path_factory.mktemp("ros2fleet") / "fleet.rrd", {}, config)
