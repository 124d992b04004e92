"""The kinematic twin on planes: it climbs what the table drives and stalls above gradeability."""

from __future__ import annotations

import math

import pytest

from mjtestbed.kernel.backends import Immobilisation, KinematicBackend
from mjtestbed.physics.characterize import plane_heightmap
from mjtestbed.physics.mobility import MobilityLookup, load_table
from mjtestbed.terrain.analysis import analyze

DT = 0.1


@pytest.fixture(scope="module")
def table():
    return load_table()


def _climb(table, slope_deg: float, ticks: int, command: float = 3.0, model: str = "table"):
    """Drive straight up (east) a plane of ``slope_deg`` from its centre; return the states."""
    an = analyze(plane_heightmap(slope_deg), slope_max_deg=30.0)
    be = KinematicBackend(
        an,
        DT,
        model=model,
        table=table,
        immobilisation=Immobilisation(time_s=5.0, progress_m=2.0, progress_window_s=10.0),
    )
    be.reset([(10.0, 36.0, 0.0)])
    return [be.step([(command, 0.0)])[0] for _ in range(ticks)]


@pytest.mark.parametrize("slope", [0.0, 10.0, 20.0, 29.0])
def test_below_gradeability_the_twin_climbs_at_the_table_speed(table, slope):
    states = _climb(table, slope, 200)
    x = [s.position_m[0] for s in states]
    # steady speed over the last 2 s against command x speed_ratio of the table (analytic:
    # on a plane the footprint gradient is the plane's, the grade along the heading is slope)
    expect = 3.0 * MobilityLookup(table).query(slope, 0.0, 3.0)["speed_ratio"]
    assert (x[-1] - x[-21]) / 2.0 == pytest.approx(expect, rel=2e-3)
    assert states[-1].pitch_deg == pytest.approx(slope, abs=1e-4)
    assert not any(s.immobilised for s in states)


@pytest.mark.parametrize("slope", [33.0, 36.0])
def test_above_gradeability_the_twin_stalls_and_is_immobilised(table, slope):
    assert slope > table.gradeability_deg()
    states = _climb(table, slope, 150)
    x0 = 10.0
    assert max(s.position_m[0] for s in states) <= x0 + 0.5  # no climb
    assert states[-1].position_m[0] < x0  # it slides back, as MuJoCo's vehicle does
    first = next(k for k, s in enumerate(states) if s.immobilised)
    assert 95 <= first <= 110  # the 10 s progress window, filled after 100 ticks


def test_the_linear_model_is_kept(table):
    lin = _climb(table, 20.0, 40, model="linear")
    v = (lin[-1].position_m[0] - lin[-11].position_m[0]) / 1.0
    assert v == pytest.approx(5.0 * (1.0 - 0.7 * 20.0 / 30.0), rel=1e-3)  # the linear cap


def test_the_twin_is_deterministic(table):
    a = _climb(table, 25.0, 30)
    b = _climb(table, 25.0, 30)
    assert a == b


def test_the_twin_turns_by_the_turning_table(table):
    an = analyze(plane_heightmap(0.0), slope_max_deg=30.0)
    be = KinematicBackend(an, DT, table=table)
    be.reset([(36.0, 36.0, 0.0)])
    states = [be.step([(0.0, 0.8)])[0] for _ in range(40)]
    rate = (states[-1].yaw_rad - states[-11].yaw_rad) / 1.0
    w, _ = MobilityLookup(table).yaw(0.0, 0.8)
    assert rate == pytest.approx(w * table.scale("yaw_rate_scale"), rel=1e-3)
    assert rate < 0.5 * 0.8  # skid steering: well under the command


@pytest.mark.parametrize("model", ["table", "linear"])
def test_a_pivot_turn_longer_than_the_stall_time_is_not_immobilised(table, model):
    """The twin's stall rule counts the tracks' sweep of a turn on the spot, as MuJoCo's does."""
    an = analyze(plane_heightmap(0.0), slope_max_deg=30.0)
    be = KinematicBackend(an, DT, model=model, table=table, immobilisation=Immobilisation())
    be.reset([(10.0, 36.0, 0.0)])
    states = [be.step([(0.0, 0.8)])[0] for _ in range(80)]  # 8 s > the 3 s stall time
    assert not any(s.immobilised for s in states)
    turned = [abs(math.remainder(s.yaw_rad - states[0].yaw_rad, math.tau)) for s in states]
    assert max(turned) > 1.0  # it did turn
