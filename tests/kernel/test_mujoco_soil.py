"""The MuJoCo vehicle on soil: firm soil is the paper's vehicle, the climb stalls just above
the soil's gradeability, RCI < VCI1 bogs it, it steers on soft soil, update_soil names a bad
analysis."""

from __future__ import annotations

import math

import pytest

from mjtestbed.errors import ConfigError
from mjtestbed.experiments.soil_gradeability import START, climbs, soil_ramp
from mjtestbed.kernel.mujoco_backend import MujocoBackend
from mjtestbed.physics.vehicle import soil_friction
from mjtestbed.terrain.analysis import analyze
from mjtestbed.terrain.presets import generate_preset
from mjtestbed.terrain.soil import load_soil_table
from mjtestbed.terrain.soil.traction import SoilTraction

TABLE = load_soil_table()


def _drive(analysis, soil, ticks=30):
    b = MujocoBackend(analysis.heightmap, 0.1, soil=soil)
    b.reset([START])
    return [b.step([(2.0, 0.1)])[0] for _ in range(ticks)]


def test_firm_soil_drives_exactly_as_no_soil():
    rock = soil_ramp(8.0, TABLE, "rock", 1.0)
    assert _drive(rock, rock) == _drive(rock, None)  # every float


def test_the_climb_stalls_just_above_the_soils_gradeability():
    limit = SoilTraction.of(soil_ramp(0.0, TABLE, "ML", 1.0)).gradeability_deg(0, 0)
    assert climbs(limit, TABLE, "ML", 1.0, physics="mujoco")
    assert not climbs(limit + 2.0, TABLE, "ML", 1.0, physics="mujoco")


def test_rci_below_vci1_bogs_the_vehicle_and_update_soil_checks_the_shape():
    bog = soil_ramp(0.0, TABLE, "CH", 1.0)
    states = _drive(bog, bog, 60)
    assert states[-1].immobilised and abs(states[-1].position_m[0] - START[0]) < 0.5
    b = MujocoBackend(bog.heightmap, 0.1)
    with pytest.raises(ConfigError, match=r"update_soil: analysis\.shape"):
        b.update_soil(analyze(generate_preset("rolling", seed=3, size=32)))


def _yaw_turned_deg(analysis, ticks=60, speed=1.0, yaw_rate=0.4):
    """Yaw (deg) the MuJoCo vehicle turns on ``analysis``' soil, commanded a steady turn."""
    b = MujocoBackend(analysis.heightmap, 0.1, soil=analysis)
    b.reset([(60.0, 8.0, 0.0)])

    def yaw(st):
        w, x, y, z = st.quat_wxyz
        return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))

    prev, total = yaw(b.step([(0.0, 0.0)])[0]), 0.0
    for _ in range(ticks):
        now = yaw(b.step([(speed, yaw_rate)])[0])
        total += (now - prev + math.pi) % (2 * math.pi) - math.pi
        prev = now
    return math.degrees(total)


def test_the_vehicle_steers_on_soft_fat_clay():
    # CH at w = 0.9 is GO (gradeability 8.4°). The tracks' force is the soil's, and so is the
    # sideways shear that resists the turn (soil_friction): it turns 29° in 6 s where firm
    # ground gives 46°. With the rock's lateral friction it turned 1.6°.
    soft = soil_ramp(0.0, TABLE, "CH", 0.9)
    assert _yaw_turned_deg(soft) > 15.0


def test_the_wheels_get_the_firm_friction_back_off_soft_soil():
    soft = soil_ramp(0.0, TABLE, "CH", 0.9)
    b = MujocoBackend(soft.heightmap, 0.1, soil=soft)
    b.reset([START])
    v = b.world.vehicles[0]
    ids = v.wheel_geom_ids["left"]
    firm = (b.world.model.geom_friction[ids, 0].copy(), b.world.model.geom_priority[ids].copy())
    b.step([(1.0, 0.0)])
    mu = soil_friction(v.config, 8.42, 0.1788)
    assert mu is not None and mu < firm[0][0]
    assert b.world.model.geom_friction[ids[0], 0] == pytest.approx(mu, rel=1e-3)
    b.update_soil(analyze(soft.heightmap))
    b.step([(1.0, 0.0)])
    assert (b.world.model.geom_friction[ids, 0] == firm[0]).all()
    assert (b.world.model.geom_priority[ids] == firm[1]).all()
    assert soil_friction(v.config, 0.0, 0.3) is None  # bogged: the ground keeps its μ
