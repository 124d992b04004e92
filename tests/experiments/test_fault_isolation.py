"""Fault isolation: an episode that raises is an ERROR row, the sweep goes on and exits 3.

The planted faults use the runner's documented test hook ($MJTESTBED_TEST_RAISE names task keys
that raise instead of running); one test raises from a real task function instead. Every sweep
runs through the real runner, the CLI ones in real subprocesses.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from mjtestbed.experiments.config import parse_experiment_config
from mjtestbed.experiments.runner import (
    EPISODES_FILE,
    ERRORS_LOG,
    PLANT_FAULT_ENV,
    Task,
    is_error,
    run_tasks,
)
from mjtestbed.experiments.twin_validation import pair_rows
from mjtestbed.runtime.resources import EXIT_FINISHED_WITH_ERRORS

CHAOS_B = Path(__file__).parents[1] / "chaos" / "chaos_b.toml"  # 4 runs x 2, 61 m map
SMALL_EPISODE = {
    "terrain": {"size": 61, "procedural": {"size": 61}},
    "mission": {"min_distance_m": 30.0, "max_ticks": 300},
}


def _cli(*args: str, plant: str | None = None, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "MUJOCO_GL": "disable"}
    env.pop(PLANT_FAULT_ENV, None)
    if plant is not None:
        env[PLANT_FAULT_ENV] = plant
    return subprocess.run(
        [sys.executable, "-m", "mjtestbed", *args],
        capture_output=True,
        text=True,
        env=env,
        cwd=cwd,
        timeout=300,
        check=False,
    )


def _lines(path: Path) -> list[str]:
    return path.read_text().splitlines()


def _b(out: Path, *extra: str, plant: str | None = None, workers: str = "2"):
    return _cli(
        "experiment", "b", "--config", str(CHAOS_B), "--out", str(out), "--no-progress",
        "--workers", workers, *extra, plant=plant, cwd=out.parent,
    )  # fmt: skip


@pytest.fixture(scope="module")
def b_reference(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("b") / "reference"
    p = _b(out, workers="1")
    assert p.returncode == 0, p.stderr
    return out


def test_experiment_b_finishes_with_an_error_row_and_retry_reruns_only_it(b_reference, tmp_path):
    out = tmp_path / "faulty"
    p = _b(out, plant="contested/0001")
    assert p.returncode == EXIT_FINISHED_WITH_ERRORS, p.stderr
    assert "Traceback" not in p.stderr
    assert "finished with errors: 1 episode(s) raised (contested/0001)" in p.stderr
    # the sweep went on: every other episode is stored, and the faulty one is an ERROR row
    recs = {json.loads(ln)["key"]: json.loads(ln) for ln in _lines(out / EPISODES_FILE)}
    assert len(recs) == 8
    bad = recs["contested/0001"]
    assert bad["status"] == "ERROR" and is_error(bad["result"])
    assert "PlantedFault" in bad["result"]["error"]
    log = (out / ERRORS_LOG).read_text()
    assert "=== contested/0001" in log and "Traceback (most recent call last)" in log
    assert "PlantedFault" in log
    # the summary counts it, excludes it, and the table says so
    res = json.loads((out / "results.json").read_text())
    assert [e["key"] for e in res["errors"]] == ["contested/0001"]
    assert res["contested"]["errors"] == 1 and res["contested"]["runs"] == 3
    assert res["permissive"]["errors"] == 0 and res["permissive"]["runs"] == 4
    assert "1 episode(s) raised (ERROR rows)" in (out / "tables.md").read_text()
    assert "ERROR" in (out / "episodes.csv").read_text()
    ref = {json.loads(ln)["key"]: json.loads(ln) for ln in _lines(b_reference / EPISODES_FILE)}
    for key, rec in recs.items():
        if key != "contested/0001":
            assert rec["result"] == ref[key]["result"]

    # --resume alone keeps the ERROR row (and still exits 3); nothing is rerun
    before = _lines(out / EPISODES_FILE)
    p = _b(out, "--resume", workers="1")
    assert p.returncode == EXIT_FINISHED_WITH_ERRORS, p.stderr
    assert "--retry-errors" in p.stderr
    assert _lines(out / EPISODES_FILE) == before

    # --resume --retry-errors reruns exactly the ERROR row; the run now equals the reference
    p = _b(out, "--resume", "--retry-errors", workers="1")
    assert p.returncode == 0, p.stderr
    after = _lines(out / EPISODES_FILE)
    assert len(after) == 8
    assert [ln for ln in before if '"contested/0001"' not in ln] == after[:7]
    assert json.loads(after[7])["key"] == "contested/0001"
    assert (out / "episodes.csv").read_text() == (b_reference / "episodes.csv").read_text()
    assert (out / "tables.md").read_text() == (b_reference / "tables.md").read_text()


def test_retry_errors_needs_resume(tmp_path):
    p = _b(tmp_path / "x", "--retry-errors")
    assert p.returncode == 2 and "--retry-errors" in p.stderr and "--resume" in p.stderr
    assert "Traceback" not in p.stderr


def _raise_on_odd(params: dict, seed: int) -> dict:
    if params["i"] % 2:
        raise ValueError(f"odd run {params['i']} cannot be simulated")
    return {"i": params["i"], "seed": seed}


def test_a_task_that_really_raises_is_an_error_row_with_its_traceback(tmp_path):
    tasks = [Task(key=f"t/{i}", params={"i": i}, seed=i) for i in range(4)]
    res = run_tasks(_raise_on_odd, tasks, out_dir=tmp_path, workers=1, progress=False)
    assert [is_error(r) for r in res] == [False, True, False, True]
    assert res[0] == {"i": 0, "seed": 0}
    assert res[1]["error"] == "ValueError: odd run 1 cannot be simulated"
    assert "in _raise_on_odd" in res[1]["traceback"]
    log = (tmp_path / ERRORS_LOG).read_text()
    assert log.count("Traceback (most recent call last)") == 2 and "=== t/3 (seed 3)" in log


def test_experiment_a_probe_error_is_counted_and_excluded(monkeypatch, tmp_path):
    from mjtestbed.experiments.a import run_a
    from mjtestbed.experiments.report import tables_a, write_a

    cfg = parse_experiment_config(
        "a",
        {
            "runs": 100,
            "terrain": {"preset": "small_test", "seed": 3},
            "physics": {"n": 2, "cell_size_m": 0.5, "hold_s": 1.0, "drive_s": 2.0},
        },
    )
    monkeypatch.setenv(PLANT_FAULT_ENV, "physics/random/*")
    res = run_a(cfg, workers=1, progress=False)
    assert len(res["errors"]) == 2 and all(
        e["key"].startswith("physics/random/") for e in res["errors"]
    )
    phys = res["physics"]
    assert phys["errors"] == 2 and phys["random"]["n"] == 0
    assert phys["terrain_aware"]["n"] == 2  # the sweep went on
    assert all(p["method"] != "random" for p in res["_probes"])
    assert "2 episode(s) raised (ERROR rows)" in tables_a(res)
    files = write_a(res, tmp_path)  # tables, CSVs and figures take the ERROR rows
    assert all((tmp_path / f).stat().st_size > 0 for f in files)


def test_sensitivity_error_rows_are_counted_per_condition(monkeypatch, tmp_path):
    from mjtestbed.experiments.report import tables_sensitivity, write_sensitivity
    from mjtestbed.experiments.sensitivity import run_sensitivity

    cfg = parse_experiment_config(
        "sensitivity",
        {
            "runs": 2,
            "terrain": {"preset": "small_test", "seed": 3},
            "slope_max_deg": [25.0, 35.0],
            "key_percentile": [70.0, 90.0],
            "spawn_probe_n": 100,
            "physics": "kinematic",
            "suts": ["greedy"],
            "interdiction_rate": [0.0, 0.4],
            "episode": SMALL_EPISODE,
        },
    )
    monkeypatch.setenv(PLANT_FAULT_ENV, "greedy/p40/0000")
    res = run_sensitivity(cfg, workers=1, progress=False)
    rows = {r["interdiction_rate"]: r for r in res["interdiction_sweep"]["greedy"]}
    assert rows[0.4]["errors"] == 1 and rows[0.4]["runs"] == 1
    assert rows[0.0]["errors"] == 0 and rows[0.0]["runs"] == 2
    assert [e["key"] for e in res["errors"]] == ["greedy/p40/0000"]
    assert "1 episode(s) raised (ERROR rows)" in tables_sensitivity(res)
    files = write_sensitivity(res, tmp_path)
    assert all((tmp_path / f).stat().st_size > 0 for f in files)
    assert "ERROR" in (tmp_path / "episodes.csv").read_text()


def test_a_twin_pair_with_an_error_row_is_left_out():
    ok = {"planner": "greedy", "condition": "permissive", "run": 0, "outcome": "COMPLETED"}
    rows = pair_rows(
        [
            {**ok, "backend": "mujoco", "ticks": 10, "fuel_on_arrival_pct": 50.0, "path": []},
            {"status": "ERROR", "error": "RuntimeError: x", "traceback": ""},
        ]
    )
    assert rows == []


SPACE = (Path(__file__).parents[1] / "data" / "tiny_space.toml").read_text()
"""A tiny contested supply-run space (``{base}``: the shipped supply run), shared by tests."""


def test_campaign_case_error_is_an_error_row_and_retry_reruns_it(tmp_path):
    from mjtestbed.kernel.config import default_config_path

    space = tmp_path / "tiny.toml"
    space.write_text(SPACE.format(base=default_config_path().as_posix()))
    out = tmp_path / "camp"
    args = ("campaign", "run", str(space), "--budget", "6", "--out", str(out), "--no-progress")
    p = _cli(*args, "--workers", "1", "--json", plant="000002", cwd=tmp_path)
    assert p.returncode == EXIT_FINISHED_WITH_ERRORS, p.stderr
    summary = json.loads(p.stdout)
    assert summary["errors"] == 1 and summary["evaluations"] == 5
    assert summary["p_violation"]["samples"] == 5
    assert "1 ERROR case(s) left out" in summary["p_violation"]["warning"]
    rows = [json.loads(ln) for ln in _lines(out / "cases.jsonl")]
    assert [r["outcome"] == "ERROR" for r in rows] == [False, False, True, False, False, False]
    assert "PlantedFault" in rows[2]["reason"] and rows[2]["case_file"] is None
    assert not (out / "cases" / "0002.toml").exists() and (out / "cases" / "0003.toml").exists()
    assert "Traceback" in (out / ERRORS_LOG).read_text()
    assert "1 case(s) raised (ERROR rows)" in (out / "report.md").read_text()
    p = _cli(*args, "--workers", "1", "--json", "--resume", "--retry-errors", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    summary = json.loads(p.stdout)
    assert summary["errors"] == 0 and summary["evaluations"] == 6
    assert (out / "cases" / "0002.toml").exists()
    assert sum(1 for _ in _lines(out / EPISODES_FILE)) == 6


def test_a_warp_batch_world_that_raises_is_an_error_row_and_the_batch_goes_on(monkeypatch):
    pytest.importorskip("mujoco_warp")
    from mjtestbed.experiments.b import run_b

    cfg = parse_experiment_config(
        "b", {"runs": 1, "physics": "warp", "episode": {"mission": {"max_ticks": 5}}}
    )
    monkeypatch.setenv("MJTESTBED_DEVICE", "cpu")
    monkeypatch.setenv(PLANT_FAULT_ENV, "contested/0000")
    res = run_b(cfg, progress=False)
    assert [e["key"] for e in res["errors"]] == ["contested/0000"]
    assert res["contested"]["errors"] == 1 and res["contested"]["runs"] == 0
    rows = {r["condition"]: r for r in res["_episodes"]}
    assert rows["contested"]["outcome"] == "ERROR"
    assert rows["permissive"]["outcome"] == "TIMEOUT" and rows["permissive"]["physics"] == "warp"
