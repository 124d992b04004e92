"""The tracked vehicle in MuJoCo: traction limit, slip, hull contacts, commands, determinism."""

import math

import mujoco
import numpy as np
import pytest

from mjtestbed.errors import PhysicsError
from mjtestbed.physics import PhysicsConfig, PhysicsWorld, VehicleConfig
from mjtestbed.physics.climb import climb
from mjtestbed.terrain.heightmap import Heightmap


def _flat(rows=41, cols=81, cell=0.5) -> Heightmap:
    return Heightmap.from_array(np.zeros((rows, cols), np.float32), cell)


def _hills(seed=0, n=161, cell=0.5) -> Heightmap:
    """Smooth random hills, slopes mostly under 20 degrees."""
    rng = np.random.default_rng(seed)
    x = np.arange(n) * cell
    elev = np.zeros((n, n))
    for _ in range(6):
        kx, ky = rng.uniform(0.05, 0.15, 2)
        px, py = rng.uniform(0, 2 * np.pi, 2)
        elev += rng.uniform(0.5, 1.5) * np.sin(kx * x + px)[None, :] * np.cos(ky * x + py)[:, None]
    return Heightmap.from_array(elev.astype(np.float32), cell)


def test_climbs_20_degrees_and_fails_35():
    ok = climb(20.0)
    assert ok.climbed
    assert ok.distance_m > 10.0  # 8 s at 2 m/s, little slip
    assert ok.mean_slip < 0.2
    fail = climb(35.0)
    assert not fail.climbed
    assert fail.distance_m < 0.0  # beyond μ = tan 32° it slides back down
    assert fail.mean_slip > 0.6


def test_traction_limit_follows_slope_max_config():
    steep = VehicleConfig(slope_max_deg=20.0)
    assert steep.friction == pytest.approx(math.tan(math.radians(22.0)))  # 2° traction margin
    assert climb(15.0, vehicle=steep).climbed
    assert not climb(23.0, vehicle=steep).climbed


def test_spawn_rests_on_surface_and_slip_is_zero_free_rolling():
    world = PhysicsWorld(_flat(), [(10.0, 10.0, 0.0)])
    t = world.telemetry()[0]
    radius = world.vehicles[0].wheel_radius_m
    assert t.position_m[2] == pytest.approx(radius, abs=0.03)  # axle one radius above ground
    assert t.speed_mps < 0.02
    assert t.wheel_contacts == 10  # the five sprung road wheels a side
    assert abs(t.pitch_deg) < 1.0 and abs(t.roll_deg) < 1.0
    world.set_tracks(0, 3.0, 3.0)
    world.advance(3.0)
    t = world.telemetry()[0]
    assert t.speed_mps == pytest.approx(3.0, abs=0.15)
    assert abs(t.slip_left) < 0.05 and abs(t.slip_right) < 0.05
    assert t.hull_collision_count == 0 and not t.immobilised


def test_wall_stalls_vehicle_with_slip_one_hull_collision_and_immobilised():
    cell = 0.25
    elev = np.zeros((81, 161), np.float32)
    elev[:, 100:] = 4.0  # a 4 m wall at x = 25 m, higher than the 1.85 m hull roof
    world = PhysicsWorld(
        Heightmap.from_array(elev, cell),
        [(15.0, 10.0, 0.0)],
        vehicle=VehicleConfig(immobile_time_s=2.0),
    )
    world.set_tracks(0, 3.0, 3.0)
    world.advance(5.0)
    t = world.telemetry()[0]
    assert t.hull_collision_count > 0
    assert t.hull_max_force_n > 1000.0
    assert t.hull_collision_geoms == ("terrain",)
    assert t.slip_left > 0.9 and t.slip_right > 0.9  # tracks spin, hull stalled
    assert t.speed_mps < 0.1
    assert t.immobilised and not t.tipped_over
    world.stop_all()
    world.advance(0.1)
    assert not world.telemetry()[0].immobilised  # not commanded to move any more


def test_vehicles_collide_with_each_other():
    world = PhysicsWorld(_flat(), [(12.0, 10.0, 0.0), (22.0, 10.0, math.pi)])
    world.set_tracks(0, 2.0, 2.0)
    world.set_tracks(1, 2.0, 2.0)
    world.advance(3.0)
    t0, t1 = world.telemetry()
    assert "vehicle_1/hull" in t0.hull_collision_geoms
    assert "vehicle_0/hull" in t1.hull_collision_geoms


def test_twist_turns_counter_clockwise_and_drives_forward():
    world = PhysicsWorld(_flat(), [(20.0, 10.0, 0.0)])
    world.set_twist(0, 0.0, 0.5)
    world.advance(2.0)
    t = world.telemetry()[0]
    assert t.heading_rad > 0.3  # turned left (CCW), skid lowers the rate below 0.5 rad/s
    assert t.track_speed_left_mps < 0 < t.track_speed_right_mps
    world.set_twist(0, 2.0, 0.0)
    world.advance(2.0)
    t2 = world.telemetry()[0]
    heading = np.array([math.cos(t2.heading_rad), math.sin(t2.heading_rad)])
    moved = np.array(t2.position_m[:2]) - np.array(t.position_m[:2])
    assert moved @ heading > 2.0


def test_ten_vehicles_in_one_scene():
    spawns = [(8.0 + 7.0 * (i % 5), 6.0 + 8.0 * (i // 5), 0.0) for i in range(10)]
    world = PhysicsWorld(_flat(rows=41, cols=101), spawns)
    assert world.n_vehicles == 10
    for i in range(10):
        world.set_twist(i, 1.0, 0.0)
    world.advance(1.0)
    tel = world.telemetry()
    assert [t.vehicle_id for t in tel] == list(range(10))
    assert all(t.wheel_contacts >= 8 and t.speed_mps > 0.8 for t in tel)
    assert all(t.hull_collision_count == 0 for t in tel)


def _rollout(seconds=10.0):
    world = PhysicsWorld(_hills(), [(25.0, 25.0, 0.3), (55.0, 50.0, 2.0)])
    rng = np.random.default_rng(42)
    states = []
    for k in range(round(seconds / 0.1)):
        if k % 10 == 0:
            for i in range(world.n_vehicles):
                world.set_twist(i, float(rng.uniform(-2.0, 6.0)), float(rng.uniform(-0.4, 0.4)))
        world.advance(0.1)
        states.append(world.state())
    return world, np.array(states), world.telemetry()


def test_ten_second_rollout_is_bitwise_identical_and_warning_free():
    w1, s1, t1 = _rollout()
    _, s2, t2 = _rollout()
    assert s1.tobytes() == s2.tobytes()
    assert t1 == t2
    # menagerie style: varied commands for 10 s, no MuJoCo warning of any kind
    assert w1.warnings() == {}
    assert all(w1.data.warning[i].number == 0 for i in range(len(w1.data.warning)))
    assert np.isfinite(s1).all()
    assert not any(t.tipped_over for t in t1)


def test_bad_spawns_and_commands_raise_clear_errors():
    hm = _flat()
    with pytest.raises(PhysicsError, match=r"x_m=100\.000.*outside the map extent"):
        PhysicsWorld(hm, [(100.0, 10.0, 0.0)])
    with pytest.raises(PhysicsError, match="outside the map extent"):
        PhysicsWorld(hm, [(1.0, 10.0, 0.0)])  # centre inside, footprint not
    world = PhysicsWorld(hm, [(20.0, 10.0, 0.0)], settle=False)
    vmax = world.vehicle_config.max_track_speed_mps
    with pytest.raises(PhysicsError, match=rf"left_mps=20\.0 is outside \[-{vmax}, {vmax}\] m/s"):
        world.set_tracks(0, 20.0, 0.0)
    with pytest.raises(PhysicsError, match="right_mps=nan"):
        world.set_tracks(0, 0.0, float("nan"))
    with pytest.raises(PhysicsError, match=r"speed_mps=-18\.0 is outside"):
        world.set_twist(0, -18.0, 0.0)
    with pytest.raises(PhysicsError, match=r"yaw_rate_radps=99\.0 is outside"):
        world.set_twist(0, 0.0, 99.0)
    with pytest.raises(PhysicsError, match="needs track speeds"):
        world.set_twist(0, 17.0, 2.0)
    with pytest.raises(PhysicsError, match=r"vehicle_id=3 is outside \[0, 0\]"):
        world.set_tracks(3, 1.0, 1.0)
    with pytest.raises(PhysicsError, match="not a positive multiple of timestep_s"):
        world.advance(0.0123)
    assert world.vehicles[0].command_mps == (0.0, 0.0)  # rejected commands changed nothing


def test_advance_runs_whole_substeps():
    world = PhysicsWorld(_flat(), [(20.0, 10.0, 0.0)], config=PhysicsConfig(timestep_s=0.005))
    assert world.time_s == 0.0  # the clock restarts after the settle
    assert world.advance(0.1) == 20
    world.step(5)
    assert world.time_s == pytest.approx(0.125)
    assert mujoco.mjtIntegrator(world.model.opt.integrator).name == "mjINT_IMPLICITFAST"


def test_boundary_wall_keeps_vehicle_on_the_map():
    hm = _flat(rows=21, cols=61)  # 30 x 10 m
    world = PhysicsWorld(hm, [(20.0, 5.0, 0.0)])
    world.set_tracks(0, 4.0, 4.0)
    world.advance(4.0)
    t = world.telemetry()[0]
    assert "boundary_east" in t.hull_collision_geoms
    assert t.position_m[0] < 30.0 and t.position_m[2] > 0.2  # stopped at the edge, not fallen


def test_respawn_reuses_the_world():
    world = PhysicsWorld(_hills(), [(25.0, 25.0, 0.0)])
    world.set_tracks(0, 3.0, 3.0)
    world.advance(1.0)
    world.respawn(0, (50.0, 40.0, math.pi / 2))
    t = world.telemetry()[0]
    assert t.position_m[:2] == pytest.approx((50.0, 40.0), abs=0.3)
    assert t.heading_rad == pytest.approx(math.pi / 2, abs=0.05)
    assert t.commanded_left_mps == 0.0 and t.speed_mps < 0.3
    z_ground = float(world.terrain.height_at(*t.position_m[:2]))
    assert 0.15 < t.position_m[2] - z_ground < 0.45  # axle about one wheel radius up


def test_telemetry_slope_pitch_and_roll_on_a_ramp():
    from mjtestbed.physics.climb import ramp_heightmap

    hm = ramp_heightmap(20.0)  # rises to the east
    world = PhysicsWorld(
        hm, [(20.0, 8.0, 0.0), (30.0, 8.0, math.pi / 2)], config=PhysicsConfig(settle_time_s=0.2)
    )
    east, north = world.telemetry()
    assert east.slope_deg == pytest.approx(20.0, abs=0.1)
    assert east.pitch_deg == pytest.approx(20.0, abs=2.0)  # facing up-slope: nose up
    assert abs(east.roll_deg) < 1.0
    assert north.pitch_deg == pytest.approx(0.0, abs=2.0)  # facing north: across the slope
    # facing north the right side is east, up-slope: roll is negative (right side down is +)
    assert north.roll_deg == pytest.approx(-20.0, abs=2.0)
