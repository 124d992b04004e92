"""Supply runs at real scale: a 5 km AO of a real DEM, fuel in litres, on both backends, and the
AO flags of the CLI (real subprocesses)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import rasterio

from mjtestbed.cli.options import ao_terrain
from mjtestbed.enums import EpisodeOutcome
from mjtestbed.errors import ConfigError
from mjtestbed.kernel import load_config, run_episode
from mjtestbed.terrain.samples import jacksboro_dem

ROOT = Path(__file__).resolve().parents[2]
REAL_SCALE = ROOT / "experiments" / "supply_run_real_scale.toml"
DEM = ROOT / "terrain" / "jacksboro_fault_dem.tif"
BBOX = "-84.228,36.5775,-84.172,36.6225"


def _cli(*args: str, tmp_path: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "MUJOCO_GL": "disable"}
    return subprocess.run(
        [sys.executable, "-m", "mjtestbed", *args],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=env,
        timeout=300,
    )


def test_shipped_dem_is_the_usgs_sample_georeferenced():
    elev, gt = jacksboro_dem()
    with rasterio.open(DEM) as src:
        np.testing.assert_array_equal(src.read(1), elev)
        assert src.crs.to_epsg() == 4326 and src.transform.to_gdal() == pytest.approx(gt)


def test_a_5_km_ao_supply_run_completes_on_the_kinematic_backend_in_litres():
    cfg = load_config(REAL_SCALE)
    assert cfg.terrain.bbox is not None and cfg.logistics.tank_l == 360.0
    summary = run_episode(cfg, 2)
    assert summary.outcome is EpisodeOutcome.COMPLETED, summary.reason
    assert summary.straight_distance_m >= cfg.mission.min_distance_m
    burnt_l = cfg.logistics.litres(summary.burn_total_pct)
    km = summary.distance_m / 1000.0
    # flat 0.75 L/km, times eq. 5's (1 + theta/30) on the AO's slopes (theta < 30 deg)
    assert 0.75 * km <= burnt_l <= 1.5 * km, f"{burnt_l:.2f} L over {km:.2f} km"
    assert cfg.logistics.litres(summary.final_fuel_pct) == pytest.approx(
        cfg.logistics.litres(cfg.logistics.initial_fuel_pct) - burnt_l
        + cfg.logistics.litres(summary.refill_total_pct)
    )  # fmt: skip


def test_the_5_km_ao_runs_in_mujoco_on_a_paged_heightfield():
    """Budget: 300 ticks (30 s) of the same AO; a whole run is benchmarks/real_scale.py's."""
    cfg = load_config(REAL_SCALE).override({"backend": "mujoco", "mission.max_ticks": 300})
    summary = run_episode(cfg, 2)
    # 102 m window, 25 m margins: over 100 m driven means the window followed the vehicle
    assert summary.distance_m > 100.0 and summary.hull_collisions == 0
    assert summary.outcome is EpisodeOutcome.TIMEOUT


def test_experiments_a_and_b_take_an_ao(tmp_path):
    b_toml = tmp_path / "b.toml"  # the shipped B, 1 run a condition, 30 s episodes
    shipped = (ROOT / "experiments" / "b.toml").read_text()
    b_toml.write_text(shipped.replace("runs = 100", "runs = 1")
                      + "\n[episode.mission]\nmax_ticks = 300\n")  # fmt: skip
    b = _cli("experiment", "b", "--config", str(b_toml), "--physics", "kinematic",
             "--workers", "1", "--terrain-file", str(DEM), "--bbox", BBOX, "--no-progress",
             "--json", "--out", str(tmp_path / "b"), tmp_path=tmp_path)  # fmt: skip
    assert b.returncode == 0, b.stderr
    b_res = json.loads(b.stdout)
    assert b_res["episode_base"]["mission"]["max_ticks"] == 300
    ao = b_res["ao"]
    assert ao["name"] == "jacksboro_fault_dem" and ao["crs"] == "EPSG:4326"
    assert ao["bbox"] == [float(v) for v in BBOX.split(",")] and ao["bbox_crs"] == "lonlat"
    assert 4.8 < ao["size_km"][0] < 5.1 and 4.8 < ao["size_km"][1] < 5.1
    from mjtestbed.experiments.a import run_a
    from mjtestbed.experiments.config import load_experiment_config, parse_experiment_config

    a_cfg = load_experiment_config("a", None)
    ao_t = ao_terrain(DEM, BBOX, "lonlat")
    terrain = {**a_cfg.terrain.model_dump(), **ao_t}
    a_cfg = parse_experiment_config("a", {**a_cfg.model_dump(mode="json"), "runs": 50,
                                          "terrain": terrain})  # fmt: skip
    res = run_a(a_cfg, physics="kinematic", progress=False)
    assert res["ao"]["name"] == "jacksboro_fault_dem" and res["terrain"]["file"] == str(DEM)
    assert res["terrain_aware"]["invalid"] == 0 and res["terrain_aware"]["n"] == 50


def test_campaign_cases_run_on_the_ao(tmp_path):
    from mjtestbed.campaigns.campaign import CampaignSettings
    from mjtestbed.cli.campaign import ao_overrides, campaign_with

    camp = campaign_with("supply_run", ao_overrides(ao_terrain(DEM, BBOX, "lonlat")),
                         CampaignSettings(budget=1), tmp_path)  # fmt: skip
    task, overrides = camp.task(0, np.full(camp.space.dims, 0.5))
    terrain = task.params["episode"]["terrain"]
    assert terrain["file"] == str(DEM) and terrain["bbox"] == [float(v) for v in BBOX.split(",")]
    assert terrain["procedural"] is None and terrain["preset"] is None
    # its case file holds the AO too (the fields it clears are null in the resolved episode)
    from mjtestbed.campaigns.cases import load_case, write_case

    info = {
        "index": 0, "seed": task.seed, "space": "supply_run", "method": "random",
        "robustness": 1.0, "outcome": "COMPLETED", "mode": "pass", "signals_digest": "0",
    }  # fmt: skip
    write_case(tmp_path / "0000.toml", info, {}, overrides, task.params)
    case = load_case(tmp_path / "0000.toml")
    assert case.episode["terrain"] == terrain and "terrain.preset" not in case.overrides
    assert case.overrides["terrain.file"] == str(DEM)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--terrain-file", str(DEM), "--bbox", "-80,30,-79.9,30.1"], "lies outside jacksboro"),
    ],
)
def test_bad_ao_on_the_cli_is_one_line(tmp_path, args, message):
    run = _cli("episode", "run", "--config", str(REAL_SCALE), "--physics", "kinematic", *args,
               tmp_path=tmp_path)  # fmt: skip
    assert run.returncode != 0 and "Traceback" not in run.stderr
    assert re.search(message, run.stderr), run.stderr
    assert len(run.stderr.strip().splitlines()) == 1


def test_ao_flags_are_checked_before_anything_runs():
    with pytest.raises(ConfigError, match=r"--bbox: .*W < E"):
        ao_terrain(DEM, "-84.2,36.6,-84.3,36.7", "lonlat")
    with pytest.raises(ConfigError, match=r"--bbox cuts an AO from --terrain-file"):
        ao_terrain(None, BBOX, "lonlat")
    with pytest.raises(ConfigError, match=r"--bbox-crs='utm' is not one of lonlat, file"):
        ao_terrain(DEM, BBOX, "utm")
    with pytest.raises(ConfigError, match=r"--terrain-file 'nope.tif' does not exist"):
        ao_terrain("nope.tif", BBOX, "lonlat")


def test_mujoco_pages_a_large_ao_by_itself():
    from mjtestbed.kernel.mujoco_backend import MujocoBackend
    from mjtestbed.kernel.scenario import build_scenario
    from mjtestbed.physics.paging import DEFAULT_WINDOW_POSTS

    cfg = load_config(REAL_SCALE).override({"terrain.physics_window_posts": None})
    backend = MujocoBackend.from_config(cfg, build_scenario(cfg, 2))
    assert backend.window_posts == DEFAULT_WINDOW_POSTS  # 5 km at 0.4 m > 1024 posts a side
