"""The MuJoCo vehicle on soil: firm soil is the paper's vehicle, the climb stalls just above
the soil's gradeability, RCI < VCI1 bogs it, update_soil names a bad analysis."""

from __future__ import annotations

import pytest

from mjtestbed.errors import ConfigError
from mjtestbed.experiments.soil_gradeability import START, climbs, soil_ramp
from mjtestbed.kernel.mujoco_backend import MujocoBackend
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
