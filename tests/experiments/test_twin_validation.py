"""``validate twin``: paired MuJoCo/twin episodes agree, and the report has the issue's keys."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from mjtestbed.cli import app
from mjtestbed.experiments.runner import task_seed
from mjtestbed.experiments.twin_validation import (
    JSON_KEYS,
    pair_rows,
    path_deviation,
    twin_tasks,
)
from mjtestbed.kernel.config import load_config


def test_path_deviation_is_the_distance_from_the_reference_polyline():
    ref = [[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]]
    dev = path_deviation([[5.0, 1.0], [9.0, 5.0], [10.0, 10.0]], ref)
    assert dev == {"mean_m": pytest.approx((1.0 + 1.0 + 0.0) / 3, abs=1e-3), "max_m": 1.0}


def test_tasks_pair_the_backends_on_experiment_b_seeds():
    tasks = twin_tasks(load_config(None).model_dump(mode="json"), 2, 2026, ["greedy"])
    assert len(tasks) == 2 * 2 * 2  # conditions x backends x runs
    by = {(t.params["condition"], t.params["backend"], t.params["run"]): t for t in tasks}
    for cond in ("permissive", "contested"):
        for i in range(2):
            m, k = by[(cond, "mujoco", i)], by[(cond, "kinematic", i)]
            assert m.seed == k.seed == task_seed(2026, i)  # Experiment B's paired seeds
            assert m.params["episode"]["backend"] == "mujoco"
            assert k.params["episode"]["backend"] == "kinematic"
    rate = {t.params["episode"]["logistics"]["interdiction_rate"] for t in tasks}
    assert rate == {0.0, 0.4}


def test_pairs_confuse_outcomes_and_measure_only_completed_ticks():
    res = [
        {"planner": "greedy", "condition": "c", "run": 0, "backend": "mujoco", "seed": 1,
         "outcome": "COMPLETED", "ticks": 200, "fuel_on_arrival_pct": 50.0, "path": [[0, 0]]},
        {"planner": "greedy", "condition": "c", "run": 0, "backend": "kinematic", "seed": 1,
         "outcome": "COMPLETED", "ticks": 210, "fuel_on_arrival_pct": 48.0, "path": [[0, 1]]},
        {"planner": "greedy", "condition": "c", "run": 1, "backend": "mujoco", "seed": 2,
         "outcome": "STARVED", "ticks": 150, "fuel_on_arrival_pct": None, "path": []},
        {"planner": "greedy", "condition": "c", "run": 1, "backend": "kinematic", "seed": 2,
         "outcome": "COMPLETED", "ticks": 400, "fuel_on_arrival_pct": 3.0, "path": []},
    ]  # fmt: skip
    rows = pair_rows(res)
    assert rows[0]["ticks_rel_err"] == pytest.approx(0.05)
    assert rows[0]["fuel_err_pp"] == pytest.approx(-2.0)
    assert rows[1]["ticks_rel_err"] is None and rows[1]["fuel_err_pp"] is None


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("twin")
    # calibration seeds (root 2028): a regression check; the evaluation seeds (2026) are the
    # committed 200-pair result, never the fast suite
    args = ["validate", "twin", "--runs", "2", "--seed", "2028", "--planners", "greedy"]
    args += ["--conditions", "permissive", "--workers", "1", "--no-progress"]
    args += ["--out", str(out), "--json"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    return json.loads(res.stdout.strip().splitlines()[-1]), out


def test_validate_twin_json_has_exactly_the_issue_keys(small_run):
    summary, out = small_run
    assert tuple(summary) == JSON_KEYS
    assert summary["runs"] == 2
    for name in ("report.md", "pairs.csv", "results.json", "fig_twin.png"):
        assert (out / name).stat().st_size > 0


def test_the_twin_agrees_with_mujoco_on_a_small_paired_set(small_run):
    summary, out = small_run
    full = json.loads((out / "results.json").read_text())
    assert summary["outcome_agreement"] == 1.0
    assert summary["confusion"] == {"COMPLETED": {"COMPLETED": 2}}
    for pair in full["pairs"]:
        assert abs(pair["ticks_rel_err"]) <= 0.10, pair  # within 10 % on each of the two
        assert pair["path_dev_mean_m"] < 1.5, pair
