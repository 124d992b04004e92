"""Progress-based immobilisation: spinning tracks on a slide are stuck, normal driving is not."""

import math

import numpy as np
import pytest

from mjtestbed.errors import ConfigError
from mjtestbed.physics import PhysicsWorld, VehicleConfig
from mjtestbed.physics.climb import ramp_heightmap
from mjtestbed.physics.config import load_config
from mjtestbed.terrain.heightmap import Heightmap


def test_spinning_tracks_on_35_degree_ramp_immobilised_within_the_window():
    cfg = VehicleConfig(immobile_progress_window_s=10.0, immobile_progress_samples=20)
    hm = ramp_heightmap(35.0, length_m=100.0)  # above the 31° gradeability: it slides back
    world = PhysicsWorld(hm, [(90.0, 8.0, 0.0)], vehicle=cfg)  # facing up-slope (east)
    world.set_tracks(0, 3.0, 3.0)
    flagged_at, min_speed, slips = None, math.inf, []
    for k in range(1, round((cfg.immobile_progress_window_s + 2.0) / 0.1) + 1):
        world.advance(0.1)
        t = world.telemetry()[0]
        min_speed = min(min_speed, t.speed_mps)
        slips.append(0.5 * (t.slip_left + t.slip_right))
        if t.immobilised:
            flagged_at = k * 0.1
            break
    assert flagged_at is not None, "commanded up a 35° ramp yet never immobilised"
    assert flagged_at <= cfg.immobile_progress_window_s + 1.0
    assert not t.tipped_over
    assert min(slips) > 0.9  # the tracks spin the whole time
    # the speed rule alone would not fire: the hull slides, never below 0.1 m/s for 5 s
    assert world.vehicles[0]._immobile_s < cfg.immobile_time_s
    world.stop_all()
    world.advance(0.1)
    assert not world.telemetry()[0].immobilised  # not commanded to move any more


def test_normal_driving_on_flat_ground_is_never_immobilised():
    hm = Heightmap.from_array(np.zeros((201, 201), np.float32), 1.0)  # 200 m square
    short = VehicleConfig(immobile_progress_window_s=10.0, immobile_progress_samples=20)
    world = PhysicsWorld(hm, [(100.0, 100.0, 0.0)], vehicle=short)  # 10 s window: strict
    schedule = [(2.0, 0.1, 15.0), (0.0, 0.0, 5.0), (1.0, -0.05, 10.0), (3.0, 0.15, 10.0)]
    for speed, yaw, duration in schedule:  # a 20 m circle, a halt, slow and brisk curves
        world.set_twist(0, speed, yaw)
        for _ in range(round(duration / 0.1)):
            world.advance(0.1)
            t = world.telemetry()[0]
            assert not t.immobilised, f"flagged at t={t.sim_time_s:.1f} s driving {speed} m/s"


def test_progress_rule_can_be_disabled_and_is_validated(tmp_path):
    hm = ramp_heightmap(35.0, length_m=100.0)
    off = VehicleConfig(immobile_progress_m=0.0, immobile_progress_window_s=10.0)
    world = PhysicsWorld(hm, [(90.0, 8.0, 0.0)], vehicle=off)
    world.set_tracks(0, 3.0, 3.0)
    world.advance(11.0)
    assert not world.telemetry()[0].immobilised  # sliding: only the disabled rule would fire
    with pytest.raises(ValueError, match="immobile_progress_window_s"):
        VehicleConfig(immobile_progress_window_s=0.0)
    path = tmp_path / "vehicle.toml"
    path.write_text("immobile_progress_samples = 1\n")
    with pytest.raises(ConfigError, match="immobile_progress_samples"):
        load_config(VehicleConfig, path)


def test_a_pivot_turn_longer_than_the_stall_time_is_not_immobilised():
    """Turning on the spot moves the tracks over the ground: the stall rule must not fire."""
    hm = Heightmap.from_array(np.zeros((101, 101), np.float32), 1.0)
    cfg = VehicleConfig()
    world = PhysicsWorld(hm, [(50.0, 50.0, 0.0)], vehicle=cfg)
    world.set_twist(0, 0.0, 0.8)
    for _ in range(round((cfg.immobile_time_s + 3.0) / 0.1)):
        world.advance(0.1)
        t = world.telemetry()[0]
        assert not t.immobilised, f"a pivot turn read as immobilised at t={t.sim_time_s:.1f} s"
    assert t.speed_mps < cfg.immobile_speed_mps  # the hull itself stayed where it was
