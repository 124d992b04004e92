"""Fleets: independent physical vehicles, each with its own platform, fuel, route and fate."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from kernel_scenarios import designed, flat

from mjtestbed.errors import ConfigError
from mjtestbed.kernel import EnvironmentLogicKernel, run_episode
from mjtestbed.kernel.config import load_config
from mjtestbed.recording.recorder import read_manifests

ROOT = Path(__file__).resolve().parents[2]
MIXED = [
    {"id": "alpha", "platform": "tracked_diesel"},
    {"id": "bravo", "platform": "wheeled_diesel", "spawn": "sampled", "goal": "sampled"},
    {"id": "charlie", "platform": "hybrid_electric", "spawn": "sampled", "goal": "sampled"},
]


@pytest.fixture(scope="module")
def mixed():
    cfg = load_config(None).override({"backend": "kinematic", "fleet.units": MIXED})
    return cfg, run_episode(cfg, 3).to_dict()


def test_each_unit_of_a_mixed_fleet_has_its_own_route_fuel_and_outcome(mixed):
    _, s = mixed
    units = {v["id"]: v for v in s["vehicles"]}
    assert list(units) == ["alpha", "bravo", "charlie"]
    assert [v["platform"] for v in units.values()] == [
        "tracked_diesel",
        "wheeled_diesel",
        "hybrid_electric",
    ]
    assert len({tuple(v["start_xy"]) for v in units.values()}) == 3  # three starts ...
    assert len({tuple(v["goal_xy"]) for v in units.values()}) == 3  # ... and three goals
    assert all(v["outcome"] == "COMPLETED" for v in units.values())
    assert s["outcome"] == "COMPLETED" and "3 of 3" in s["reason"]
    assert s["ticks"] == max(v["ticks"] for v in units.values())  # the mission ends last
    # the top-level figures are the first unit's
    assert s["distance_m"] == units["alpha"]["distance_m"]
    assert s["fuel_on_arrival_pct"] == units["alpha"]["fuel_on_arrival_pct"]
    # a wheeled platform burns differently per metre than a tracked one
    per_m = {k: v["burn_total_pct"] / v["distance_m"] for k, v in units.items()}
    assert per_m["alpha"] != pytest.approx(per_m["bravo"], rel=0.02)


def test_a_fleet_episode_is_deterministic_and_its_manifest_holds_every_unit(mixed):
    cfg, s = mixed
    assert run_episode(cfg, 3).to_dict() == s
    k = EnvironmentLogicKernel(cfg, 3)
    m = k.reset()
    assert [e.id for e in m.entities if e.id != "goal"] == ["alpha", "bravo", "charlie"]
    k.close()


def test_a_fleet_episode_records_every_unit_in_each_manifest(mixed, rerun_home, tmp_path):
    cfg, _ = mixed
    path = tmp_path / "fleet.rrd"
    s = run_episode(cfg.override({"mission.max_ticks": 40}), 3, record=path)
    texts = read_manifests(path)
    assert len(texts) == s.ticks + 1  # tick 0 and every tick
    last = json.loads(texts[-1])
    assert [e["id"] for e in last["entities"] if e["id"] != "goal"] == ["alpha", "bravo", "charlie"]


def test_the_mission_rule_decides_the_episode_outcome(mixed):
    cfg, _ = mixed
    # alpha arrives at tick 255, bravo and charlie need ~390 ticks: stop at 300
    base = cfg.override({"mission.max_ticks": 300})
    all_ = run_episode(base, 3)
    one = run_episode(base.override({"fleet.mission": "k_of_n", "fleet.k": 1}), 3)
    alpha = run_episode(base.override({"fleet.mission": "unit", "fleet.unit": "alpha"}), 3)
    bravo = run_episode(base.override({"fleet.mission": "unit", "fleet.unit": "bravo"}), 3)
    assert [v.outcome.value for v in all_.vehicles] == ["COMPLETED", "TIMEOUT", "TIMEOUT"]
    assert all_.outcome.value == "TIMEOUT" and "first short: unit 'bravo'" in all_.reason
    assert one.outcome.value == "COMPLETED" and "1 of 3" in one.reason
    assert alpha.outcome.value == "COMPLETED" and "unit 'alpha'" in alpha.reason
    assert bravo.outcome.value == "TIMEOUT" and "unit 'bravo'" in bravo.reason


def test_followers_drive_themselves_behind_their_lead_and_arrive_with_it():
    units = [
        {"id": "lead"},
        {"id": "second", "role": "follower", "follow": "lead"},
        {"id": "third", "role": "follower", "follow": "lead"},
    ]
    cfg = load_config(None).override({"backend": "kinematic", "fleet.units": units})
    k = EnvironmentLogicKernel(cfg, 3)
    k.reset()
    gaps, lead_speeds = [], []
    while not k.done:
        rec = k.step()
        lead_speeds.append(rec.commands["lead"].forward_mps)
        p = {u: rec.states[u].position_m for u in ("lead", "second", "third")}
        if k.tick > 60 and k.units[0].outcome is None:
            gaps.append(
                (
                    ((p["lead"][0] - p["second"][0]) ** 2 + (p["lead"][1] - p["second"][1]) ** 2)
                    ** 0.5,
                    ((p["second"][0] - p["third"][0]) ** 2 + (p["second"][1] - p["third"][1]) ** 2)
                    ** 0.5,
                )
            )
    k.close()
    assert k.outcome.value == "COMPLETED"
    assert [u.outcome.value for u in k.units] == ["COMPLETED"] * 3
    # they keep their gap (15 m on the trail; straight-line gaps are a little shorter in bends)
    nearest = min(min(g) for g in gaps)
    assert 8.0 < nearest and max(max(g) for g in gaps) < 25.0
    assert all(u.hull_collisions == 0 for u in k.units)
    # the lead leaves its followers speed in hand: at most lead_speed_factor of the top speed
    top = cfg.vehicle.max_speed_mps * cfg.fleet.lead_speed_factor
    assert max(lead_speeds) == pytest.approx(top) and cfg.fleet.lead_speed_factor < 1.0


def test_a_fleets_vehicles_collide_in_mujoco_when_driven_into_each_other():
    sc = designed(flat(81), (20.0, 40.0), (60.0, 40.0))
    units = [
        {"id": "east", "spawn": [28.0, 40.0], "goal": [52.0, 40.0], "sut": "direct"},
        {"id": "west", "spawn": [52.0, 40.0], "goal": [28.0, 40.0], "sut": "direct"},
    ]
    cfg = load_config(None).override(
        {
            "backend": "mujoco",
            "fleet.units": units,
            "mission.max_ticks": 120,
            "terrain.physics_cell_size_m": 1.0,
        }
    )
    k = EnvironmentLogicKernel(cfg, 0, scenario=sc)
    k.reset()
    contact = False
    while not k.done:
        rec = k.step()
        contact |= all(rec.states[u].hull_collision_count > 0 for u in ("east", "west"))
    k.close()
    assert contact, "the two hulls never touched"
    assert all(u.hull_collisions >= 1 for u in k.units)
    e, w = (k.states[u].position_m[0] for u in ("east", "west"))
    assert w - e > 4.0  # they stopped against each other, hull to hull, not through


@pytest.mark.parametrize(
    ("units", "rule"),
    [
        ([], "fleet.units is empty: a fleet needs at least one vehicle"),
        ([{"id": "a", "platform": "hovercraft"}], "platform profile='hovercraft' is not one of"),
        ([{"id": "a"}, {"id": "a"}], "id 'a' is given to two units"),
        ([{"id": "a", "role": "follower"}], "role='follower' needs follow"),
        ([{"id": "a"}, {"id": "b", "role": "follower", "follow": "z"}], "follows 'z'"),
    ],
)
def test_a_bad_fleet_gets_a_one_line_error_naming_the_field(units, rule):
    with pytest.raises(ConfigError, match=rule):
        load_config(None).override({"fleet.units": units})


def test_a_spawn_the_terrain_cannot_satisfy_is_named():
    cfg = load_config(None).override(
        {"backend": "kinematic", "fleet.units": [{"id": "a", "spawn": [5000.0, 10.0]}]}
    )
    with pytest.raises(ConfigError, match=r"fleet.units\[0\] \(id 'a'\): spawn=.*outside the map"):
        EnvironmentLogicKernel(cfg, 1)


def test_episode_run_lists_the_fleets_vehicles_from_the_shipped_example(tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "mjtestbed", "episode", "run", "--config",
         str(ROOT / "experiments" / "fleet_mixed.toml"), "--seed", "3", "--json"],
        capture_output=True, text=True, check=True, cwd=tmp_path,
    )  # fmt: skip
    s = json.loads(out.stdout)
    assert [v["id"] for v in s["vehicles"]] == ["alpha", "bravo", "charlie"]
    assert all(v["outcome"] for v in s["vehicles"])


def test_the_fleet_benchmark_prints_its_figures():
    out = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "fleet.py"), "--quick"],
        capture_output=True, text=True, check=True, cwd=ROOT / "benchmarks",
    ).stdout  # fmt: skip
    for figure in ("machine:", "mujoco scaling:", "real time:", "kinematic:", "convoy:"):
        assert figure in out, out
    assert "ratio" in out and "real time (goal >= 5)" in out
