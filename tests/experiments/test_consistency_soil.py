"""The consistency audit per soil and moisture state: the MuJoCo drive on the soil, the states."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from mjtestbed.enums import TerrainClass
from mjtestbed.errors import ConfigError
from mjtestbed.experiments.consistency import drive_route, summarise
from mjtestbed.kernel.config import load_config
from mjtestbed.kernel.scenario import build_scenario
from mjtestbed.terrain.heightmap import Heightmap
from mjtestbed.terrain.mobility import mobility_analysis
from mjtestbed.terrain.soil import SoilLayer, analyze_soil, load_soil_table
from mjtestbed.terrain.soil.layer import rci_of


def _clay_band():
    """Flat 81 x 41 m ground of gravel with a saturated fat-clay (CH) band at x 30-45 m over
    the northern 21 rows (y 20-40 m); the southern rows stay gravel."""
    hm = Heightmap.from_array(np.zeros((41, 81), np.float32), 1.0)
    table = load_soil_table()
    codes = np.full(hm.shape, table.code_of("GW"), np.uint8)
    codes[:21, 30:46] = table.code_of("CH")
    wet = np.ones(hm.shape, np.float32)
    layer = SoilLayer(codes, wet, rci_of(codes, wet, table), table, "wet", "uniform")
    slope_only = mobility_analysis(hm, 30.0)
    return slope_only, analyze_soil(slope_only, layer)


def test_the_drive_bogs_where_saturated_clay_is_no_go_and_passes_around_it():
    slope_only, soil = _clay_band()
    assert np.all(soil.classes[10, 31:45] == TerrainClass.NO_GO)  # RCI < VCI1: bogged
    across = np.column_stack([np.linspace(10.0, 70.0, 31), np.full(31, 30.0)])  # row 10
    res = drive_route(soil, across, max_ticks=300)
    assert res["outcome"] == "stopped", res
    f = res["failure"]
    assert (f["soil"], f["cls"], f["cause"]) == ("CH", "NO_GO", "traction")
    assert 29.0 < f["x_m"] < 46.0
    # the same route on the slope-only classes: no soil on the tracks, no soil in the failure
    assert drive_route(slope_only, across, max_ticks=300)["outcome"] == "completed"
    # the route the classes allow (the gravel rows) is driven to the goal on the soil
    around = np.column_stack([np.linspace(10.0, 70.0, 31), np.full(31, 10.0)])  # row 30
    r, c = soil._nearest_rc(around[:, 0], around[:, 1])
    assert not np.any(soil.classes[r, c] == TerrainClass.NO_GO)
    assert drive_route(soil, around, max_ticks=300)["outcome"] == "completed"


def test_summaries_without_soil_have_no_soil_breakdown_and_soil_ones_count_by_type():
    plain = {"seed": 1, "outcome": "completed", "failure": None}
    assert "by_soil" not in summarise([plain])
    fail = {"seed": 2, "outcome": "stopped", "failure": {"cause": "traction", "soil": "CH"}}
    out = summarise([{**plain, "route_soil_cells": {"CH": 3, "GW": 9}},
                     {**fail, "route_soil_cells": {"CH": 2}}])  # fmt: skip
    assert out["by_soil"]["CH"]["route_cells"] == 5 and out["by_soil"]["GW"]["failures"] == 0
    assert out["by_soil"]["CH"]["failures"] == out["by_soil"]["CH"]["by_cause"]["traction"] == 1


def test_the_wetness_field_is_hashed_only_when_set():
    cfg = load_config(None).override({"terrain.soil.climate": "wet"})
    assert cfg.config_hash() == "d9f920a5f7a28663"  # as before the field existed
    assert cfg.override({"terrain.soil.wetness": 1.0}).config_hash() != cfg.config_hash()
    with pytest.raises(ConfigError, match="wetness sets every cell's moisture"):
        cfg.override({"terrain.soil.wetness": 1.0, "terrain.soil.rain_h": 2.0})


def test_a_moisture_state_puts_every_soil_cell_at_its_wetness():
    from mjtestbed.terrain.analysis import analyze
    from mjtestbed.terrain.soil.spec import SoilSpec, soil_analysis

    hm = Heightmap.from_array(np.zeros((40, 40), np.float32), 2.0)
    layer = soil_analysis(analyze(hm), SoilSpec(climate="wet", wetness=0.9), 3).soil.layer
    soil = layer.type_code != 0
    assert soil.any() and np.all(layer.wetness[soil] == np.float32(0.9))


def _cli(*args: str, tmp_path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "mjtestbed", "validate", "consistency", *args],
        capture_output=True,
        text=True,
        env={**os.environ, "MUJOCO_GL": "disable"},
        cwd=tmp_path,
        timeout=300,
    )


_TINY_SET = {"terrain.size": 61, "terrain.procedural.size": 61, "mission.min_distance_m": 40}
_TINY = (
    *(a for k, v in _TINY_SET.items() for a in ("--set", f"{k}={v}")),
    "--runs", "1", "--workers", "1", "--no-progress", "--json", "--soil-climate", "wet",
)  # fmt: skip


def test_states_run_and_the_json_is_broken_down_by_state_and_soil(tmp_path):
    out = tmp_path / "audit"
    p = _cli(*_TINY, "--set", "mission.max_ticks=400", "--soil-states", "0.5,saturated",
             "--out", str(out), tmp_path=tmp_path)  # fmt: skip
    assert p.returncode == 0, p.stderr
    res = json.loads(p.stdout)
    assert list(res["by_state"]) == ["w0.5", "w1"] and res["runs"] == 2
    assert res["testbed_failures"] == 0
    sat = res["by_state"]["w1"]
    assert sat["wetness"] == 1.0 and sat["by_outcome"] == {"completed": 1}
    assert sum(s["route_cells"] for s in sat["by_soil"].values()) > 0
    # saturated, every fat-clay cell is NO_GO (bogged); the route keeps off what the classes call
    # NO_GO, and MuJoCo drives it to the goal on the soil
    (line,) = (out / "w1" / "episodes.jsonl").read_text().splitlines()
    ep = json.loads(line)["result"]
    assert ep["outcome"] == "completed" and ep["route_no_go_points"] == 0
    cfg = load_config(None).override({**_TINY_SET, "terrain.soil.climate": "wet"})
    sc = build_scenario(cfg.override({"terrain.soil.wetness": 1.0}), ep["seed"])
    layer = sc.analysis.soil.layer
    clay = layer.type_code == layer.table.code_of("CH")
    assert clay.any() and np.all(sc.analysis.classes[clay] == TerrainClass.NO_GO)
    assert (out / "failures.csv").read_text().startswith("state,seed,tick,cause,")
    report = (out / "report.md").read_text()
    assert "| w1 | 1 | 1 | 0 |" in report and "moisture states w0.5, w1" in report


def test_soil_options_without_states_run_every_state(tmp_path):
    out = tmp_path / "audit"
    p = _cli(*_TINY, "--set", "mission.max_ticks=3", "--out", str(out), tmp_path=tmp_path)
    assert p.returncode == 0, p.stderr
    res = json.loads(p.stdout)
    assert list(res["by_state"]) == ["w0", "w0.5", "w0.75", "w0.9", "w1"]
    assert all((out / k / "episodes.jsonl").is_file() for k in res["by_state"])


def test_bad_states_are_one_line_errors(tmp_path):
    for args, says in (
        (("--soil-climate", "wet", "--soil-states", "0,wet"), "--soil-states='0,wet': 'wet'"),
        (("--soil-climate", "wet", "--soil-states", "1.5"), "--soil-states='1.5'"),
        (("--soil-states", "1"), "--soil-states needs a soil layer"),
        (("--set", "terrain.soil.wetness=2"), "terrain.soil.wetness"),
    ):
        p = _cli("--runs", "1", "--out", str(tmp_path / "x"), *args, tmp_path=tmp_path)
        assert p.returncode == 2, (args, p.stderr)
        assert says in p.stderr and "Traceback" not in p.stderr, p.stderr
