"""The twin's soil calibration: the shipped table, its errors, and that it makes the kinematic
twin follow MuJoCo's vehicle on soft soil where the uncalibrated twin does not."""

from __future__ import annotations

from pathlib import Path

import pytest

from mjtestbed.errors import ConfigError
from mjtestbed.experiments.soil_twin import (
    excess_plane,
    identity,
    steady_speed,
    steady_yaw_rate,
)
from mjtestbed.physics.soil_mobility import (
    SoilMobility,
    default_soil_mobility_path,
    load_soil_mobility,
)


def test_the_shipped_table_loads_and_writes_back_the_same():
    table = load_soil_mobility()
    assert table.excess_share[-1] == 1.0
    assert load_soil_mobility(default_soil_mobility_path()) == table
    twin = SoilMobility(table)
    assert twin.speed_factor(1.0, 3.0) == twin.yaw_factor(2.0, 1.5, 0.4) == 1.0  # firm: none


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (("[1.0, 1.0, 1.0]]\n", "[1.0, 1.0, 1.1]]\n"), "at excess_share 1.0 .* must all be 1.0"),
        (("command_mps = [1.5, 3.0, 5.0]", "command_mps = [1.5, 5.0]"), "speed_factor must be"),
        (("excess_share = [0.02", "excess_share = [0.2"), "must rise strictly"),
    ],
)
def test_a_broken_table_gets_one_line_naming_the_rule(tmp_path: Path, edit, message):
    text = default_soil_mobility_path().read_text()
    assert edit[0] in text
    bad = tmp_path / "soil_mobility.toml"
    bad.write_text(text.replace(edit[0], edit[1], 1))
    with pytest.raises(ConfigError, match=message) as err:
        load_soil_mobility(bad)
    assert "\n" not in str(err.value) and str(bad) in str(err.value)
    with pytest.raises(ConfigError, match="does not exist"):
        load_soil_mobility(tmp_path / "missing.toml")


def _soil_effect(share, physics, twin, command=2.0, turn=(1.5, 0.6)):
    """(speed, yaw rate) on soil at ``share`` as shares of the same vehicle's on firm ground."""
    soil, firm = excess_plane(share), excess_plane(None)
    speed = steady_speed(soil, physics, command, twin) / steady_speed(firm, physics, command, twin)
    yaw = steady_yaw_rate(soil, physics, *turn, twin) / steady_yaw_rate(firm, physics, *turn, twin)
    return speed, yaw


def test_the_calibrated_twin_follows_mujoco_on_soft_soil():
    share = 0.07  # between the table's posts: very soft clay, the vehicle barely turns
    mj_v, mj_w = _soil_effect(share, "mujoco", None)
    cal_v, cal_w = _soil_effect(share, "kinematic", None)  # the shipped calibration
    raw_v, raw_w = _soil_effect(share, "kinematic", identity())
    assert abs(cal_v - mj_v) < 0.02 < abs(raw_v - mj_v)
    assert abs(cal_w - mj_w) < 0.2 < 0.8 < abs(raw_w - mj_w)
