"""MuJoCo Warp worlds (cpu device) against native MuJoCo: settle and drive on the same hfields.

All the Warp tests build the same vehicle scene (hfield, boundary walls, tracked vehicle), so
Warp compiles one set of kernels for the whole directory (cached on disk afterwards).
"""

from __future__ import annotations

import numpy as np
import pytest

from mjtestbed.kernel.config import load_config
from mjtestbed.kernel.mujoco_backend import MujocoBackend
from mjtestbed.kernel.scenario import build_scenario
from mjtestbed.physics import PhysicsWorld, Spawn
from mjtestbed.physics.warp import WarpWorld

SEEDS = (12345, 777)  # two maps: each world collides with its own hfield


@pytest.fixture(scope="module")
def setup():
    cfg = load_config(None)
    scs = [build_scenario(cfg, s) for s in SEEDS]
    template = MujocoBackend.from_config(cfg, scs[0])
    spawns = np.array([(*sc.start_xy, sc.start_yaw_rad) for sc in scs])
    return scs, template, spawns


def _two_map_batch(setup) -> WarpWorld:
    scs, t, spawns = setup
    return WarpWorld(
        [sc.heightmap for sc in scs],
        spawns,
        map_index=[0, 1],
        vehicle=t.vehicle,
        config=t.physics,
        device="cpu",
    )


@pytest.fixture(scope="module")
def worlds(setup):
    scs, t, spawns = setup
    warp = _two_map_batch(setup)
    settled = warp.states()
    natives = [
        PhysicsWorld(sc.heightmap, [Spawn(*sp)], vehicle=t.vehicle, config=t.physics)
        for sc, sp in zip(scs, spawns, strict=True)
    ]
    return warp, settled, natives


def test_vehicle_and_its_sphere_wheels_settle_on_the_hfield_as_in_native_mujoco(worlds):
    warp, _, natives = worlds
    tel = warp.telemetry()
    wheels = natives[0].vehicles[0].road_wheel_body_ids
    xpos = warp.d.xpos.numpy()
    for i, nat in enumerate(natives):
        t = nat.telemetry()[0]
        # Hull and every road wheel (a sphere on the hfield) rest where native MuJoCo puts them.
        assert np.abs(tel.position_m[i] - t.position_m).max() < 5e-3
        assert np.abs(xpos[i, wheels] - nat.data.xpos[wheels]).max() < 5e-3
        assert np.abs(np.abs(tel.quat_wxyz[i] @ np.array(t.quat_wxyz)) - 1.0) < 1e-5
        assert tel.wheel_contacts[i] == t.wheel_contacts == 10
        assert tel.hull_collision_count[i] == t.hull_collision_count == 0
        assert tel.slope_deg[i] == pytest.approx(t.slope_deg)
    assert not tel.immobilised.any()
    assert (warp.overflow() == 0).all()


def test_a_batch_is_reproducible_on_the_same_device(setup, worlds):
    _, settled, _ = worlds
    assert np.array_equal(_two_map_batch(setup).states(), settled)


def test_driving_tracks_native_mujoco_per_world_command(worlds):
    warp, _, natives = worlds
    yaw = np.array([0.2, -0.2])
    for _ in range(10):  # 1 s at 10 Hz, 20 sub-steps a tick
        warp.set_twist(np.array([3.0, 3.0]), yaw)
        warp.step(20)
        for nat, w in zip(natives, yaw, strict=True):
            nat.set_twist(0, 3.0, float(w))
            nat.step(20)
    tel = warp.telemetry()
    for i, nat in enumerate(natives):
        t = nat.telemetry()[0]
        assert np.hypot(*(tel.position_m[i, :2] - t.position_m[:2])) < 0.05
        assert tel.speed_mps[i] == pytest.approx(t.speed_mps, abs=0.05)
        assert tel.heading_rad[i] == pytest.approx(t.heading_rad, abs=0.01)
        assert tel.pitch_deg[i] == pytest.approx(t.pitch_deg, abs=0.3)
        assert tel.track_speed_left_mps[i] == pytest.approx(t.track_speed_left_mps, abs=0.05)
        assert abs(tel.slip_left[i]) < 0.1 and abs(t.slip_left) < 0.1
        assert tel.wheel_contacts[i] == t.wheel_contacts
    # The two worlds turned opposite ways under their own commands.
    assert tel.heading_rad[0] - tel.heading_rad[1] > 0.2
    assert not tel.immobilised.any()
