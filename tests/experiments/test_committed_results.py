"""Committed results reproduce: a sample of the rows of every table in experiments/results/,
rerun with today's code, equals the committed text byte for byte.

Folders that the results README calls historical ran with the defaults of their day, which
their manifests do not hold; they are rerun with those settings, named here with the reason.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mjtestbed.campaigns.cases import replay_case
from mjtestbed.experiments.reproduce import committed_lines, rerun_rows, rerun_spawn_rows
from mjtestbed.runtime.float_platform import float_platform

RESULTS = Path(__file__).resolve().parents[2] / "experiments" / "results"
LINEAR_TWIN = {"vehicle.kinematic_model": "linear"}  # before the calibrated twin (issue 14)
EPISODE_TABLES = {
    "b": {},
    "b_permissive": {},
    "c": {},
    "b_kinematic_table": {},
    "sensitivity_table": {},
    "b_kinematic": LINEAR_TWIN,
    "sensitivity": {**LINEAR_TWIN, "terrain.mobility.classifier": "point"},  # before issue 12
}
ROWS_PER_TABLE = 3
MUJOCO_CAMPAIGNS_PLATFORM = "x86_64/avx512f"
"""The CPU family the committed MuJoCo campaigns replay byte for byte on (where they ran)."""


def _sample(n_rows: int, name: str) -> list[int]:
    """A fixed sample of row numbers per table (its first row and two drawn by name)."""
    rng = np.random.default_rng(sum(map(ord, name)))
    return sorted({0, *rng.choice(n_rows, ROWS_PER_TABLE - 1, replace=False).tolist()})


@pytest.mark.parametrize("name", sorted(EPISODE_TABLES))
def test_committed_episode_rows_reproduce_byte_for_byte(name):
    folder = RESULTS / name
    committed = committed_lines(folder, "episodes.csv")
    rows = _sample(len(committed), name)
    rerun = rerun_rows(folder, rows, EPISODE_TABLES[name])
    for i, line in zip(rows, rerun, strict=True):
        assert line == committed[i], f"{name}/episodes.csv row {i}"


@pytest.mark.parametrize("name", ["a", "a_point"])
def test_committed_spawns_reproduce_byte_for_byte(name):
    folder = RESULTS / name
    assert rerun_spawn_rows(folder) == committed_lines(folder, "spawns.csv")


@pytest.mark.parametrize(
    "name", ["supply_run", "supply_run_mujoco", "terrain_stress", "terrain_stress_mujoco"]
)
def test_committed_campaign_cases_replay_identically(name):
    cases = sorted((RESULTS / "campaigns" / name / "cases").glob("*.toml"))
    assert cases, f"campaigns/{name} holds no case files"
    # MuJoCo's last bits differ between CPU families (mjtestbed.runtime.float_platform): on
    # another family than the one the campaign ran on, a MuJoCo case's robustness and outcome
    # must replay exactly, and the digest of its per-tick signals may differ.
    other_family = name.endswith("_mujoco") and float_platform() != MUJOCO_CAMPAIGNS_PLATFORM
    for path in cases[:2]:
        replay = replay_case(path)["replay"]
        if other_family:
            differences = [d for d in replay["differences"] if not d.startswith("signals_digest")]
            assert not differences, f"campaigns/{name}/{path.name}: {differences}"
        else:
            assert replay["identical"], f"campaigns/{name}/{path.name}: {replay['differences']}"
