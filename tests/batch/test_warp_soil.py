"""The Warp worlds on soil (cpu device): each world's soft soil caps its tracks and resists its
hull as the CPU MuJoCo backend's does, firm soil is the paper's vehicle, and a world's new soil
(weather) reaches its slot."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mjtestbed.errors import ConfigError, PhysicsError
from mjtestbed.experiments.soil_gradeability import START, soil_ramp
from mjtestbed.kernel.mujoco_backend import MujocoBackend
from mjtestbed.kernel.warp_backend import WarpWorlds
from mjtestbed.terrain.analysis import analyze
from mjtestbed.terrain.presets import generate_preset
from mjtestbed.terrain.soil import load_soil_table

TABLE = load_soil_table()
TICKS = 12
DRIVE = (2.0, 0.1)


@pytest.fixture(scope="module")
def ramps():
    return {
        "bog": soil_ramp(0.0, TABLE, "CH", 1.0),  # RCI < VCI1: bogged
        "soft": soil_ramp(3.0, TABLE, "ML", 1.0),  # soft: slower, turns less
        "rock": soil_ramp(8.0, TABLE, "rock", 1.0),  # firm: the paper's vehicle
    }


def _warp(slots, ticks=TICKS):
    """Each slot ``(analysis, soil)`` one Warp world, all driven ``ticks`` ticks at DRIVE."""
    backend = WarpWorlds(
        [MujocoBackend(an.heightmap, 0.1, soil=soil) for an, soil in slots], device="cpu"
    )
    n = len(slots)
    backend.reset_worlds(list(range(n)), [[START]] * n)
    for _ in range(ticks):
        states = backend.step_worlds(list(range(n)), [[DRIVE]] * n)
    return backend, [s[0] for s in states]


def _cpu(analysis, soil, ticks=TICKS):
    b = MujocoBackend(analysis.heightmap, 0.1, soil=soil)
    b.reset([START])
    for _ in range(ticks):
        state = b.step([DRIVE])[0]
    return state


def _moved(state) -> float:
    return math.hypot(state.position_m[0] - START[0], state.position_m[1] - START[1])


def test_warp_worlds_on_soil_drive_as_the_cpu_mujoco_vehicle(ramps):
    bog, soft, rock = ramps["bog"], ramps["soft"], ramps["rock"]
    backend, (on_bog, bare_bog, on_soft, on_rock) = _warp(
        [(bog, bog), (bog, None), (soft, soft), (rock, rock)]
    )
    assert backend.world.soil
    assert _moved(on_bog) < 0.05 < 2.0 < _moved(bare_bog)  # the soil holds it, not the map
    cpu_soft = _cpu(soft, soft)
    gap = math.hypot(*(np.subtract(on_soft.position_m[:2], cpu_soft.position_m[:2])))
    assert gap < 0.05 and _moved(on_soft) < _moved(_cpu(soft, None)) - 0.1
    # firm soil: the same vehicle as a batch built without soil, float for float
    _, (no_soil,) = _warp([(rock, None)])
    assert on_rock == no_soil


def test_a_slots_new_soil_reaches_its_warp_worlds(ramps):
    bog = ramps["bog"]
    backend = WarpWorlds([MujocoBackend(bog.heightmap, 0.1, soil=bog)], device="cpu")
    backend.reset([START])
    backend.update_world_soil(0, soil_ramp(0.0, TABLE, "rock", 1.0))  # dried out: firm
    for _ in range(TICKS):
        state = backend.step([DRIVE])[0]
    assert _moved(state) > 2.0
    with pytest.raises(ConfigError, match=r"update_soil: analysis\.shape"):
        backend.update_world_soil(0, analyze(generate_preset("rolling", seed=3, size=32)))
    with pytest.raises(PhysicsError, match=r"friction must be a \(1,\) array"):
        backend.world.set_soil([0.0], [0.0], 0.1, [0.5, 0.5])
    with pytest.raises(PhysicsError, match="resistance_n holds a value that is negative"):
        backend.world.set_soil([0.0], [-1.0], 0.1, [np.nan])
    bare = WarpWorlds([MujocoBackend(bog.heightmap, 0.1)], device="cpu")
    bare.reset([START])
    with pytest.raises(ConfigError, match="built without soil"):
        bare.update_world_soil(0, bog)
    with pytest.raises(PhysicsError, match="built without soil=True"):
        bare.world.set_soil([np.nan], [0.0], 0.1, [np.nan])
