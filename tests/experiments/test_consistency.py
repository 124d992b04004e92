"""The consistency audit: MuJoCo drives routes planned on the classes; stops are counted."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from mjtestbed.enums import TerrainClass
from mjtestbed.experiments.consistency import drive_route, stop_cause, summarise
from mjtestbed.terrain.heightmap import Heightmap
from mjtestbed.terrain.mobility import mobility_analysis


def _face(face_deg: float) -> Heightmap:
    """Flat ground, a 12 m face at ``face_deg`` rising east from x = 30 m, flat again."""
    x = np.arange(81.0)
    t = math.tan(math.radians(face_deg))
    z = np.clip(x - 30.0, 0.0, 12.0) * t
    return Heightmap.from_array(np.broadcast_to(z, (31, 81)).astype(np.float32), 1.0)


def test_audit_finds_a_corridor_face_planted_too_steep_for_the_physics():
    hm = _face(38.0)
    honest = mobility_analysis(hm, 30.0)
    assert np.all(honest.classes[15, 31:41] == TerrainClass.NO_GO)
    # Plant the defect: call the whole map corridor, so the route runs up the 38° face.
    planted = replace(
        honest, classes=np.full(hm.shape, np.uint8(TerrainClass.MOBILITY_CORRIDOR), np.uint8)
    )
    route = np.column_stack([np.linspace(8.0, 72.0, 33), np.full(33, 15.0)])
    res = drive_route(planted, route, max_ticks=450)
    assert res["outcome"] == "stopped", res
    f = res["failure"]
    assert f["cause"] == "traction"
    assert f["cls"] == "MOBILITY_CORRIDOR"
    assert 26.0 < f["x_m"] < 44.0  # at the foot of the face or on it
    assert f["heading_from_fall_line_deg"] < 30.0  # it was facing up the face
    out = summarise([{"seed": 1, **res}, {"seed": 2, "outcome": "completed", "failure": None}])
    assert out["runs"] == 2 and out["testbed_failures"] == 1
    assert out["by_cause"] == {
        "traction": 1,
        "side_slip": 0,
        "hull_contact": 0,
        "rollover": 0,
        "spawn": 0,
    }
    assert out["failures"][0]["seed"] == 1


def test_a_start_the_physics_refuses_is_a_spawn_failure():
    hm = _face(10.0)
    an = mobility_analysis(hm, 30.0)
    route = np.array([[1.0, 15.0], [40.0, 15.0]])  # starts 1 m from the edge: no room for a hull
    res = drive_route(an, route, max_ticks=10)
    assert res["outcome"] == "stopped" and res["failure"]["cause"] == "spawn"
    assert "outside the map extent" in res["failure"]["error"]


def test_stop_cause_reads_the_window():
    from types import SimpleNamespace as T

    def tel(x, y, heading=0.0, hull=0, tipped=False):
        return T(
            position_m=(x, y, 0.0),
            heading_rad=heading,
            hull_collision_count=hull,
            tipped_over=tipped,
        )

    assert stop_cause([tel(0, 0), tel(0.2, 0)]) == "traction"
    assert stop_cause([tel(0, 0), tel(0.2, -3.0)]) == "side_slip"
    assert stop_cause([tel(0, 0, hull=1), tel(0.2, -3.0)]) == "hull_contact"
    assert stop_cause([tel(0, 0, hull=1), tel(0, 0, tipped=True)]) == "rollover"


def _cli(*args: str, tmp_path) -> subprocess.CompletedProcess:
    env = {**os.environ, "MUJOCO_GL": "disable"}
    return subprocess.run(
        [sys.executable, "-m", "mjtestbed", "validate", "consistency", *args],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=300,
    )


@pytest.mark.slow
def test_validate_consistency_cli_drives_held_back_seeds(tmp_path):
    out = tmp_path / "audit"
    p = _cli("--runs", "1", "--out", str(out), "--json", "--workers", "1", tmp_path=tmp_path)
    assert p.returncode == 0, p.stderr
    res = json.loads(p.stdout)
    assert {"runs", "testbed_failures", "by_cause"} <= set(res)
    assert res["runs"] == 1 and res["testbed_failures"] == 0
    assert set(res["by_cause"]) == {"traction", "side_slip", "hull_contact", "rollover", "spawn"}
    saved = json.loads((out / "results.json").read_text())
    assert saved["mobility"]["classifier"] == "footprint" and saved["seed"] == 2027
    assert (out / "failures.csv").read_text().startswith("seed,tick,cause,")
    assert "testbed failures: 0" in (out / "report.md").read_text()
    # --resume keeps the finished run and does not drive it again.
    again = _cli("--runs", "1", "--out", str(out), "--json", "--resume", tmp_path=tmp_path)
    assert again.returncode == 0 and json.loads(again.stdout)["runs"] == 1


def test_validate_consistency_refuses_bad_flags(tmp_path):
    p = _cli("--runs", "0", tmp_path=tmp_path)
    assert p.returncode == 2 and "--runs=0" in p.stderr and "Traceback" not in p.stderr
    p = _cli("--sut", "direct", "--runs", "1", "--out", str(tmp_path / "x"), tmp_path=tmp_path)
    assert p.returncode == 2 and "sut='direct'" in p.stderr


# A 61 m map and a 60 m minimum start-goal distance: some terrains hold no admissible pair.
# Under root seed 2032, run 0's first draw has none and its first redraw has one.
_TIGHT = (
    "--set", "terrain.size=61", "--set", "terrain.procedural.size=61",
    "--set", "mission.max_ticks=400", "--workers", "1", "--no-progress", "--json",
)  # fmt: skip


def test_a_draw_without_an_admissible_pair_is_skipped_and_redrawn_from_the_run_stream(tmp_path):
    from mjtestbed.experiments.runner import task_seed

    out = tmp_path / "audit"
    p = _cli("--runs", "1", "--seed", "2032", "--set", "mission.min_distance_m=60", *_TIGHT,
             "--out", str(out), tmp_path=tmp_path)  # fmt: skip
    assert p.returncode == 0, p.stderr
    res = json.loads(p.stdout)
    assert res["runs"] == 1 and res["skipped_draws"] == 1
    saved = json.loads((out / "results.json").read_text())
    run_seed = task_seed(2032, 20, 0)
    (skip,) = saved["skips"]
    assert skip["run_seed"] == skip["seed"] == run_seed
    assert "no admissible start/goal pair at min_distance_m=60" in skip["reason"]
    assert saved["skipped_runs"] == 0
    # the audit drove the redraw: the next seed of the run's own stream
    assert "skipped draws (no admissible start/goal pair" in (out / "report.md").read_text()
    assert set(saved["by_outcome"]) <= {"completed", "stopped", "timeout", "no_route"}
    assert task_seed(run_seed, 1) != run_seed


def test_runs_whose_every_draw_is_skipped_end_skipped_and_the_audit_goes_on(tmp_path):
    from mjtestbed.experiments.consistency import REDRAWS

    out = tmp_path / "audit"
    p = _cli("--runs", "2", "--set", "mission.min_distance_m=1000", *_TIGHT, "--out", str(out),
             tmp_path=tmp_path)  # fmt: skip
    assert p.returncode == 0, p.stderr
    res = json.loads(p.stdout)
    assert res["by_outcome"] == {"skipped": 2} and res["testbed_failures"] == 0
    assert res["skipped_draws"] == 2 * (REDRAWS + 1)
    assert json.loads((out / "results.json").read_text())["skipped_runs"] == 2


def test_a_run_that_raises_is_an_error_row_and_the_audit_exits_3(tmp_path):
    from mjtestbed.experiments.runner import PLANT_FAULT_ENV

    out = tmp_path / "audit"
    env = {**os.environ, "MUJOCO_GL": "disable", PLANT_FAULT_ENV: "consistency/greedy/00001"}
    p = subprocess.run(
        [sys.executable, "-m", "mjtestbed", "validate", "consistency", "--runs", "2",
         "--set", "mission.min_distance_m=1000", *_TIGHT, "--out", str(out)],
        capture_output=True, text=True, env=env, cwd=tmp_path, timeout=300,
    )  # fmt: skip
    assert p.returncode == 3, p.stderr
    assert "1 run(s) raised (consistency/greedy/00001)" in p.stderr
    res = json.loads((out / "results.json").read_text())
    assert res["runs"] == 1 and [e["key"] for e in res["errors"]] == ["consistency/greedy/00001"]
    assert "1 run(s) raised (ERROR rows" in (out / "report.md").read_text()
    assert "PlantedFault" in (out / "errors.log").read_text()


def test_in_the_soil_states_an_error_row_points_at_its_states_log(tmp_path):
    from mjtestbed.experiments.runner import PLANT_FAULT_ENV

    out = tmp_path / "audit"
    env = {**os.environ, "MUJOCO_GL": "disable", PLANT_FAULT_ENV: "consistency/greedy/00001"}
    p = subprocess.run(
        [sys.executable, "-m", "mjtestbed", "validate", "consistency", "--runs", "2",
         "--set", "mission.min_distance_m=1000", *_TIGHT, "--soil-climate", "wet",
         "--soil-states", "0", "--out", str(out)],
        capture_output=True, text=True, env=env, cwd=tmp_path, timeout=300,
    )  # fmt: skip
    assert p.returncode == 3, p.stderr
    assert f"tracebacks in {out / '<state>' / 'errors.log'}" in " ".join(p.stderr.split())
    (log,) = out.glob("*/errors.log")
    assert "PlantedFault" in log.read_text() and not (out / "errors.log").exists()
