"""MuJoCo episodes end to end, custom Python SUTs, and convoys of kinematic followers."""

from __future__ import annotations

import itertools
import math

from kernel_scenarios import designed, flat, ridge

from mjtestbed.enums import EpisodeOutcome, OperationalStatus
from mjtestbed.kernel import EnvironmentLogicKernel, run_episode
from mjtestbed.sut import Command


def test_mujoco_supply_run_completes_with_a_resupply(base_config):
    s = run_episode(base_config, 3, backend="mujoco")
    assert s.backend == "mujoco"
    assert s.outcome is EpisodeOutcome.COMPLETED
    assert s.service.success >= 1
    assert 0.0 < s.mean_slip < 0.5  # tracks slip a little on hills (physics, not zero)
    assert s.fuel_on_arrival_pct == s.final_fuel_pct


def test_mujoco_vehicle_stalls_on_a_no_go_flank(base_config):
    cfg = base_config.override({"backend": "mujoco", "vehicle.immobilised_time_s": 2.0})
    sc = designed(ridge(), (8.0, 50.0), (92.0, 50.0))
    k = EnvironmentLogicKernel(cfg, 0, scenario=sc, sut="direct")
    k.reset()
    while not k.done:
        k.step()
    assert k.outcome is EpisodeOutcome.IMMOBILIZED
    assert k.states["vehicle-0"].position_m[0] < 30.0  # stuck at the foot of the 45° flank
    assert k.states["vehicle-0"].slip_left > 0.5  # tracks spinning


class WaypointSut:
    """A minimal custom SUT: drive at the goal by waypoint, ask for fuel below 50 %."""

    name = "waypoint"

    def reset(self, context):
        self.goal = context.goal_xy
        self.entity_id = context.entity_id

    def observe(self, manifest, telemetry):
        fuel = 100.0
        if manifest is not None:
            fuel = next(e.fuel_pct for e in manifest.entities if e.id == self.entity_id)
        return Command(waypoint_xy=self.goal, request_resupply=fuel < 50.0)


def test_a_python_sut_can_drive_by_waypoint(base_config):
    sc = designed(flat(), (10.0, 20.0), (90.0, 80.0))
    cfg = base_config.override({"logistics.r_base": 0.5})
    k = EnvironmentLogicKernel(cfg, 0, scenario=sc, sut=WaypointSut())
    k.reset()
    while not k.done:
        k.step()
    assert k.outcome is EpisodeOutcome.COMPLETED
    assert k.service_counts()["success"] >= 1
    assert k.sut_name == "waypoint"


def test_convoy_followers_trail_the_lead(base_config):
    sc = designed(flat(201), (20.0, 100.0), (190.0, 100.0))
    cfg = base_config.override({"entities": 5, "logistics.r_base": 0.01})
    k = EnvironmentLogicKernel(cfg, 0, scenario=sc)
    m0 = k.reset()
    assert [e.id for e in m0.entities] == [f"vehicle-{i}" for i in range(5)] + ["goal"]
    for _ in range(200):
        rec = k.step()
    xs = [rec.states[f"vehicle-{i}"].position_m[0] for i in range(5)]
    assert xs == sorted(xs, reverse=True)  # lead first, then each follower behind
    gaps = [a - b for a, b in itertools.pairwise(xs)]
    assert all(math.isclose(g, 12.0, abs_tol=0.5) for g in gaps)
    fuels = [e.fuel_pct for e in rec.manifest.entities if e.kind.value == "TRACKED_VEHICLE"]
    assert all(f < 100.0 for f in fuels)  # every entity burns its own fuel
    statuses = [e.status for e in rec.manifest.entities if e.id != "goal"]
    assert all(s is OperationalStatus.NOMINAL for s in statuses)


def test_physical_followers_drive_to_their_trail_slots(base_config):
    # The point classes keep seed 3's original route, on which the 5 m slot tolerance was set
    # (the footprint classes move the start 39 m east, onto a route with a sharper turn).
    cfg = base_config.override(
        {
            "backend": "mujoco",
            "entities": 4,
            "physical_followers": 2,
            "terrain.mobility.classifier": "point",
        }
    )
    k = EnvironmentLogicKernel(cfg, 3)
    m0 = k.reset()
    assert k.physical_ids == ["vehicle-0", "vehicle-1", "vehicle-2"]
    assert len(k.backend.world.vehicles) == 3  # two followers are MuJoCo vehicles too
    start = {e.id: e.position_m for e in m0.entities}
    for _ in range(150):
        rec = k.step()
    for i in (1, 2):
        st = rec.states[f"vehicle-{i}"]
        sx, sy, _ = k._convoy.slot(i)
        assert math.dist(st.position_m[:2], (sx, sy)) < 5.0  # keeping its place in the convoy
        assert math.dist(st.position_m[:2], start[f"vehicle-{i}"][:2]) > 20.0
    sx, sy, _ = k._convoy.slot(3)
    assert math.dist(rec.states["vehicle-3"].position_m[:2], (sx, sy)) < 1e-6  # kinematic
