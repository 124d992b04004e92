"""Experiment C's terrain axis: the shipped procedural map and a DEM AO, one set of conditions
each; the procedural rows are those committed before the axis."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import pytest

from mjtestbed.errors import ConfigError
from mjtestbed.experiments.c import c_tasks, episode_rows_c, run_c
from mjtestbed.experiments.config import load_experiment_config, parse_experiment_config
from mjtestbed.experiments.episodes import supply_run
from mjtestbed.experiments.report.common import write_csv_rows
from mjtestbed.experiments.runner import Task, run_tasks, task_seed

BEFORE = Path(__file__).parent / "data" / "c_rows_before_terrains.csv"
"""Two rows of the committed experiments/results/c/episodes.csv before the terrain axis (git
7cbcf1c): nearest-t4 runs 30 and 31, the shortest episodes of that run."""


def _shipped(**changes) -> object:
    data = load_experiment_config("c").model_dump(mode="json")
    return parse_experiment_config("c", {**data, **changes})


def test_the_terrain_axis_names_its_conditions_and_pairs_the_runs_within_a_terrain():
    cfg = _shipped(runs=3)
    tasks = c_tasks(cfg)
    names = list(dict.fromkeys(t.params["condition"] for t in tasks))
    assert names == [
        "nearest-t0", "covered-t0", "nearest-t2", "covered-t2", "nearest-t4", "covered-t4",
        "jacksboro-nearest-t0", "jacksboro-covered-t0", "jacksboro-nearest-t2",
        "jacksboro-covered-t2", "jacksboro-nearest-t4", "jacksboro-covered-t4",
    ]  # fmt: skip
    for t in tasks:  # paired: run i shares task_seed(root, i) on each terrain
        assert t.seed == task_seed(cfg.seed, t.params["run"])
        assert t.key == f"{t.params['condition']}/{t.params['run']:04d}"
    dem = [t for t in tasks if t.params["terrain"] == "jacksboro"]
    ground = dem[-1].params["episode"]["terrain"]
    assert ground["file"].endswith("terrain/jacksboro_fault_dem.tif") and ground["preset"] is None
    assert ground["procedural"] is None and ground["resample_m"] == 6.0
    threats = dem[-1].params["episode"]["resupply"]["threats"]
    assert len(threats) == 4 and threats[0]["radius_m"] == 180.0
    hills = tasks[0].params["episode"]
    assert hills["terrain"]["procedural"]["name"] == "supply_run_rolling"
    assert hills["mission"]["max_ticks"] == 1500  # the DEM's overrides stay on the DEM
    fewer = c_tasks(_shipped(runs=3, terrains=[*_dumped(cfg)[:1], {**_dumped(cfg)[1], "runs": 1}]))
    assert sum(t.params["terrain"] == "jacksboro" for t in fewer) == 6  # its own runs
    unpaired = c_tasks(_shipped(runs=1, paired=False))  # the first terrain keeps its branches
    assert unpaired[0].seed == task_seed(cfg.seed, 1000, 0)
    assert unpaired[6].seed == task_seed(cfg.seed, 1006, 0)


def _dumped(cfg) -> list[dict]:
    return [t.model_dump(mode="json") for t in cfg.terrains]


def test_the_procedural_rows_are_the_ones_committed_before_the_terrain_axis():
    with BEFORE.open() as fh:
        before = list(csv.DictReader(fh))
    tasks = {t.key: t for t in c_tasks(load_experiment_config("c"))}
    chosen = [tasks[f"{r['condition']}/{int(r['run']):04d}"] for r in before]
    rows = episode_rows_c(chosen, [supply_run(t.params, t.seed) for t in chosen])
    buf = io.StringIO(newline="")
    write_csv_rows(buf, rows)
    now = list(csv.DictReader(io.StringIO(buf.getvalue())))
    for old, new in zip(before, now, strict=True):
        assert new.pop("terrain") == "procedural"
        assert new == old  # every committed column, as written


def test_a_dem_episode_runs_end_to_end_its_tankers_meet_the_units_and_both_terrains_report(
    tmp_path,
):
    from mjtestbed.experiments.report import write_outputs

    cfg = _shipped(runs=1, planners=["covered"], threat_densities=[2])
    hills, dem = _dumped(cfg)
    hills["episode"] = {"mission": {"max_ticks": 50}}
    dem["runs"] = None  # the experiment's: 1
    dem["episode"] = {
        **dem["episode"],
        "mission": {**dem["episode"]["mission"], "max_ticks": 400},
        "logistics": {**dem["episode"]["logistics"], "initial_fuel_pct": 45.0},
    }
    cfg = _shipped(runs=1, planners=["covered"], threat_densities=[2], terrains=[hills, dem])
    res = run_c(cfg, workers=1, progress=False)
    _, row = res["_episodes"]
    assert (row["terrain"], row["condition"], row["threats"]) == (
        "jacksboro",
        "jacksboro-covered-t2",
        2,
    )
    assert row["rendezvous"] >= 1 and row["fuel_delivered_pct"] > 0, row
    terrain = res["terrains"][1]
    assert terrain["threat"]["radius_m"] == 180.0 and terrain["ao"]["grid"] == [155, 150]
    assert terrain["ao"]["file"] == "jacksboro_fault_dem.tif"  # as given, no local path
    assert [c["terrain"] for c in res["conditions"]] == ["procedural", "jacksboro"]
    write_outputs("c", res, tmp_path, config=cfg.model_dump(mode="json"), run={})
    tables = (tmp_path / "tables.md").read_text()
    assert "### procedural: the episode's own map (1 runs a condition)" in tables
    assert "### jacksboro: jacksboro_fault_dem.tif, bbox (-84.2912" in tables
    assert "0.89 x 0.93 km (150 x 155 posts)" in tables
    assert (tmp_path / "fig_c_logistics.png").stat().st_size > 0


@pytest.mark.parametrize(
    ("terrains", "says"),
    [
        ([{"name": "procedural"}, {"name": "procedural"}], "terrains: Value error, terrains"),
        ([{"name": "Hills"}], "terrains.0.name: String should match pattern"),
        ([{"name": "ao", "bbox": [0, 0, 1, 1]}], "terrain 'ao': bbox and resample_m cut an AO"),
        ([{"name": "ao", "file": "jacksboro_fault_dem.tif", "runs": 0}], "terrains.0.runs"),
        ([], "terrains: Tuple should have at least 1 item"),
    ],
)
def test_a_bad_terrain_entry_is_refused_by_its_field(terrains, says):
    with pytest.raises(ConfigError, match=r"^experiment c: ") as err:
        parse_experiment_config("c", {"terrains": terrains}, source="experiment c")
    assert says in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize(
    ("terrain", "says"),
    [
        ({"name": "ao", "file": "no_such.tif"}, "terrains.ao.file='no_such.tif' is neither"),
        (
            {"name": "ao", "episode": {"mission": {"max_ticks": 0}}},
            "experiment c terrains.ao: experiment episode overrides: mission.max_ticks",
        ),
    ],
)
def test_a_terrain_that_makes_no_episode_is_refused_by_its_field(terrain, says):
    with pytest.raises(ConfigError) as err:
        c_tasks(_shipped(terrains=[terrain]))
    assert says in str(err.value) and "\n" not in str(err.value)


def test_terrain_file_replaces_the_terrain_axis_with_its_ao():
    from mjtestbed.cli.experiment import _load
    from mjtestbed.cli.options import ao_terrain

    dem = Path(__file__).resolve().parents[2] / "terrain" / "jacksboro_fault_dem.tif"
    ao = ao_terrain(dem, "-84.2912,36.4813,-84.2804,36.4904", "lonlat")
    cfg = _load("c", None, None, 1, ao)
    (terrain,) = cfg.terrains
    assert (terrain.name, terrain.file, terrain.episode) == ("ao", str(dem), {})
    tasks = c_tasks(cfg)
    assert tasks[0].key == "nearest-t0/0000"  # the one terrain keeps the bare names
    assert tasks[0].params["episode"]["terrain"]["bbox"] == [-84.2912, 36.4813, -84.2804, 36.4904]


def _stored(params: dict, seed: int) -> dict:
    return {"outcome": "COMPLETED"}


def test_a_run_folder_from_before_the_terrain_axis_is_refused_in_one_line(tmp_path):
    """Its records lack the terrain label, so resume names that and runs nothing. The episodes
    themselves are unchanged (the rows above), so MODEL_VERSIONS stays as it is."""
    cfg = _shipped(runs=1, terrains=[{"name": "procedural"}])
    (first, *_) = c_tasks(cfg)
    old = {k: v for k, v in first.params.items() if k != "terrain"}
    run_tasks(_stored, [Task(first.key, old, first.seed)], out_dir=tmp_path, workers=1,
              progress=False)  # fmt: skip
    with pytest.raises(ConfigError) as err:
        run_c(cfg, out_dir=tmp_path, resume=True, workers=1, progress=False)
    says = str(err.value)
    assert "episode 'nearest-t0/0000' was run with other params" in says and "\n" not in says
    assert 'terrain: not stored, now "procedural"' in says
