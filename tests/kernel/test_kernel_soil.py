"""Soil in the episode: the classes every layer sees become soil- and moisture-aware, and the
paper's configuration (no soil, or climate "paper") keeps every result."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from single_vehicle_cases import CASES, FIXTURE

from mjtestbed.enums import TerrainClass
from mjtestbed.errors import ConfigError
from mjtestbed.kernel import EnvironmentLogicKernel, load_config, run_episode
from mjtestbed.kernel.scenario import build_scenario

KIN = {"backend": "kinematic", "mission.max_ticks": 60}
WET = {"climate": "wet", "rain_mm_h": 10.0, "rain_h": 8.0}


def test_no_soil_and_the_paper_climate_keep_every_result():
    cfg = load_config(None).override(KIN)
    plain = run_episode(cfg, 4).to_dict()
    paper = run_episode(cfg.override({"terrain.soil": {"climate": "paper"}}), 4).to_dict()
    assert cfg.terrain.soil is None
    for key in plain:
        if key != "config_hash":  # the paper climate is a setting written down
            assert paper[key] == plain[key], key
    # the hash of a config without the section is the one pinned before the section existed
    pinned = json.loads(FIXTURE.read_text())["kinematic_permissive"]["summary"]["config_hash"]
    permissive = load_config(None).override(CASES["kinematic_permissive"][0])
    assert permissive.config_hash() == pinned
    assert load_config(None).override(KIN).config_hash() == plain["config_hash"]


def test_rain_on_wet_soil_turns_corridor_no_go_and_the_planner_avoids_it():
    cfg = load_config(None).override(KIN)
    dry = build_scenario(cfg.override({"terrain.soil": {"climate": "arid"}}), 4)
    wet = build_scenario(cfg.override({"terrain.soil": WET}), 4)
    assert dry.analysis.soil is not None and wet.analysis.soil is not None
    no_go = [int(np.sum(s.analysis.classes == TerrainClass.NO_GO)) for s in (dry, wet)]
    assert no_go[1] > no_go[0] * 1.2, no_go  # soft ground the vehicle cannot carry
    k = EnvironmentLogicKernel(cfg.override({"terrain.soil": WET}), 4)
    k.reset()
    route = np.asarray(k.units[0].sut.route)
    hm = k.scenario.heightmap
    cells = [hm.xy_to_rc(x, y) for x, y in route]
    classes = k.scenario.analysis.classes
    assert all(classes[round(float(r)), round(float(c))] != TerrainClass.NO_GO for r, c in cells)
    k.close()


def test_a_bad_soil_section_is_named():
    with pytest.raises(ConfigError, match=r"terrain\.soil"):
        load_config(None).override({"terrain.soil": {"climate": "wet", "lookup": "x.toml"}})


def test_episode_run_takes_the_soil_options(tmp_path):
    base = [sys.executable, "-m", "mjtestbed", "episode", "run", "--physics", "kinematic"]
    base += ["--seed", "4", "--set", "mission.max_ticks=60", "--json"]
    dry = subprocess.run(base, capture_output=True, text=True, timeout=120)
    wet = subprocess.run([*base, "--soil-climate", "wet", "--soil-rain", "10,8"],
                         capture_output=True, text=True, timeout=120)  # fmt: skip
    assert dry.returncode == 0 and wet.returncode == 0, wet.stderr
    assert json.loads(wet.stdout)["start_xy"] != json.loads(dry.stdout)["start_xy"]
    bad = subprocess.run([*base, "--soil-climate", "paper", "--soil-rain", "1,1"],
                         capture_output=True, text=True, timeout=120)  # fmt: skip
    assert bad.returncode == 2 and bad.stderr.strip().splitlines() == [
        "error: --soil-climate paper means no soil layer; drop the other --soil-* options"
    ]
