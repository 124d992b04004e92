"""``mjtestbed experiment c``: the logistics stress test from the CLI, its outputs, resume."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from mjtestbed.experiments.c import episode_figures
from mjtestbed.experiments.stats import mean_ci, paired_difference
from mjtestbed.paths import data_dir

EXE = [sys.executable, "-m", "mjtestbed"]
ENV = {**os.environ, "MUJOCO_GL": "disable"}


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [*EXE, "experiment", "c", *args], capture_output=True, text=True, env=ENV, timeout=300
    )


@pytest.fixture(scope="module")
def small_c(tmp_path_factory) -> Path:
    """The shipped Experiment C on its procedural map at 1 run, 0 and 2 threats (4 fleet
    episodes): its terrain axis, the last tables, is cut (the default is that map alone)."""
    text = (data_dir("experiments") / "c.toml").read_text()
    text = text[: text.index("[[terrains]]")]
    text = text.replace("runs = 40", "runs = 1").replace(
        "threat_densities = [0, 2, 4]", "threat_densities = [0, 2]"
    )
    path = tmp_path_factory.mktemp("c") / "c.toml"
    path.write_text(text)
    return path


def test_experiment_c_reports_each_planner_and_density_and_resumes_to_the_same_bytes(
    small_c, tmp_path
):
    out = tmp_path / "c"
    args = ["--config", str(small_c), "--workers", "2", "--out", str(out), "--no-progress"]
    first = _run(*args, "--json")
    assert first.returncode == 0, first.stderr
    res = json.loads(first.stdout)
    assert [(c["planner"], c["threats"]) for c in res["conditions"]] == [
        ("nearest", 0), ("covered", 0), ("nearest", 2), ("covered", 2)
    ]  # fmt: skip
    for c in res["conditions"]:
        assert c["runs"] == 1 and c["errors"] == 0 and c["units"] == 3 and c["tankers"] == 3
        assert 0.0 <= c["unit_completion"]["mean"] <= 1.0
        done = c["units_completed"] + c["starvations"] + c["units_interdicted"]
        assert done + c["units_stuck"] + c["units_timeout"] == c["units"]
        assert c["fuel_delivered_pct"]["n"] == 1  # one run: a mean, no interval
        assert c["unit_completion"]["ci_low"] is None
    if res["conditions"][0]["tankers_lost"] == 0:
        assert res["conditions"][0]["tanker_loss"]["mean"] == 0.0
    assert [c["threats"] for c in res["comparisons"]] == [0, 2]
    assert res["checks"][0]["passed"] is None  # 1 paired run: too few to judge
    for name in ("tables.md", "episodes.csv", "conditions.csv", "fig_c_logistics.png"):
        assert (out / name).stat().st_size > 0
    with (out / "episodes.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 4 and {r["planner"] for r in rows} == {"nearest", "covered"}
    # paired: run i of every condition has the same seed
    assert len({r["seed"] for r in rows if r["run"] == "0"}) == 1
    tables = (out / "tables.md").read_text()
    assert "Experiment C" in tables and "covered" in tables
    assert "| 0 | nearest | 1 |" in tables

    before = (out / "results.json").read_bytes()
    again = _run(*args, "--resume")  # nothing left to run: the same results
    assert again.returncode == 0, again.stderr
    assert (out / "results.json").read_bytes() == before


@pytest.mark.parametrize(
    ("extra", "says"),
    [
        (["--set-planners"], "planners includes 'external' (a lockstep SUT plans the logistics)"),
        (["--physics", "warp"], "experiment c runs fleets, which a MuJoCo Warp batch does not"),
    ],
)
def test_what_experiment_c_cannot_do_is_one_line(small_c, tmp_path, extra, says):
    if extra == ["--set-planners"]:  # an external planner, and no SUT to plan
        small_c, extra = _with_planners(small_c, tmp_path, '["nearest", "external"]'), []
    r = _run("--config", str(small_c), "--out", str(tmp_path / "c"), *extra)
    assert r.returncode == 2, r.stderr
    assert says in r.stderr and "Traceback" not in r.stderr


def _with_planners(config: Path, tmp_path: Path, planners: str, densities: str = "[0, 2]") -> Path:
    text = config.read_text().replace('planners = ["nearest", "covered"]', f"planners = {planners}")
    path = tmp_path / "c_planners.toml"
    path.write_text(text.replace("threat_densities = [0, 2]", f"threat_densities = {densities}"))
    return path


def test_an_external_logistics_sut_runs_experiment_c_and_its_nearest_equals_the_builtin(
    small_c, tmp_path
):
    client = Path(__file__).resolve().parents[2] / "bridge" / "clients" / "python" / "sut_client.py"
    cfg = _with_planners(small_c, tmp_path, '["nearest", "external"]', "[4]")
    out = tmp_path / "c"
    r = _run("--config", str(cfg), "--out", str(out), "--workers", "1", "--no-progress",
             "--sut-cmd", f"{sys.executable} {client} --logistics {{endpoint}}")  # fmt: skip
    assert r.returncode == 0, r.stderr
    with (out / "episodes.csv").open() as fh:
        rows = {row["planner"]: row for row in csv.DictReader(fh)}
    assert set(rows) == {"nearest", "external"}
    differ = {k for k in rows["nearest"] if rows["nearest"][k] != rows["external"][k]}
    assert differ <= {"planner", "condition", "task_id", "config_hash"}, differ
    assert "external" in (out / "tables.md").read_text()


def test_an_episode_without_tankers_that_drive_is_refused_by_name(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text("runs = 2\n[episode]\nsut = 'greedy'\n")
    r = _run("--config", str(cfg), "--out", str(tmp_path / "c"))
    assert r.returncode == 2
    assert "episode.resupply.model must be 'rendezvous'" in r.stderr, r.stderr


def test_intervals_of_shares_stay_in_bounds_and_the_paired_difference_is_signed():
    m = mean_ci([1.0, 1.0, 0.0], bounds=(0.0, 1.0))
    assert m["n"] == 3 and m["ci_low"] == 0.0 and m["ci_high"] == 1.0
    assert mean_ci([]) == {"n": 0, "mean": None, "ci_low": None, "ci_high": None}
    d = paired_difference({0: 0.0, 1: 0.0, 2: 0.0, 3: 1 / 3}, {0: 1.0, 1: 2 / 3, 2: 1.0, 3: 1.0})
    assert d["mean"] == pytest.approx(0.8333, abs=1e-4) and d["excludes_zero"]
    assert not paired_difference({0: 0.5, 1: 0.5}, {0: 0.0, 1: 1.0})["excludes_zero"]


def test_episode_figures_count_units_and_tankers_apart():
    vehicles = [
        {"role": "manoeuvre", "outcome": "COMPLETED", "reason": "reached the goal",
         "refill_total_pct": 60.0, "service": {"denial": 0}},
        {"role": "manoeuvre", "outcome": "IMMOBILIZED", "reason": "interdicted by threat t1",
         "refill_total_pct": 0.0, "service": {"denial": 1}},
        {"role": "tanker", "outcome": "STARVED", "reason": "fuel exhausted",
         "refill_total_pct": 99.0, "service": {"denial": 0}},
    ]  # fmt: skip
    f = episode_figures(
        {"vehicles": vehicles, "rendezvous_waits_s": [12.5], "outcome": "IMMOBILIZED", "ticks": 9}
    )
    assert (f["units"], f["units_completed"], f["units_interdicted"], f["units_stuck"]) == (
        2, 1, 1, 0
    )  # fmt: skip
    assert (f["tankers"], f["tankers_lost"], f["fuel_delivered_pct"]) == (1, 1, 60.0)
    assert f["waits_s"] == [12.5] and f["denials"] == 1
