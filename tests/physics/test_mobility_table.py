"""The mobility table: the shipped one loads and reproduces, bad tables are refused by field."""

from __future__ import annotations

import copy
import math
import tomllib

import numpy as np
import pytest

from mjtestbed.errors import ConfigError
from mjtestbed.physics.characterize import measure_cell
from mjtestbed.physics.mobility import (
    FIELDS,
    UNITS,
    MobilityLookup,
    default_table_path,
    load_table,
    parse_table,
)


def _small() -> dict:
    """A valid 4 x 2 x 1 table written down by hand (not measured)."""
    g = [-20.0, 0.0, 15.0, 33.0]
    ratio = [[[0.95], [0.9]], [[0.99], [0.95]], [[0.93], [0.9]], [[-0.5], [-0.6]]]
    stopped = [[[False], [False]], [[False], [False]], [[False], [False]], [[True], [True]]]
    ones = [[[1.0], [1.0]] for _ in g]
    return {
        "format": "mjtestbed.mobility",
        "format_version": 1,
        "units": dict(UNITS),
        "grade_deg": g,
        "side_slope_deg": [0.0, 20.0],
        "command_mps": [3.0],
        "speed_ratio": ratio,
        "stopped": stopped,
        "drift_mps": [[[0.0], [0.01]] for _ in g],
        "slip": [[[0.01], [0.02]] for _ in g],
        "speed_reading_ratio": ones,
        "fuel_per_m_pct": [[[0.9], [1.0]], [[0.9], [1.0]], [[1.4], [1.5]], [[math.nan]] * 2],
        "rise_time_s": ones,
        "turn_speed_mps": [0.0, 3.0],
        "yaw_command_rps": [0.2, 0.8],
        "yaw_rate_ratio": [[0.1, 0.5], [0.1, 0.5]],
        "yaw_rise_time_s": [[0.2, 0.4], [0.5, 0.9]],
    }


def test_a_hand_written_table_is_valid_and_interpolates():
    t = parse_table(_small())
    lk = MobilityLookup(t)
    q = lk.query(7.5, 0.0, 3.0)  # halfway between 0 and 15 degrees
    assert q["speed_ratio"] == pytest.approx(0.5 * (0.99 + 0.93))
    assert lk.query(40.0, 0.0, 3.0)["speed_ratio"] == pytest.approx(-0.5)  # clamped, stalled
    assert t.gradeability_deg() == 33.0
    w, rise = lk.yaw(1.5, 0.5)  # halfway in speed and in yaw command
    assert w == pytest.approx(0.5 * 0.3) and rise == pytest.approx(0.5)


def _broken(path: tuple, value) -> dict:
    d = copy.deepcopy(_small())
    node = d
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    return d


@pytest.mark.parametrize(
    ("data", "field"),
    [
        (_broken(("units", "grade_deg"), "rad"), "units: grade_deg='rad' must be 'deg'"),
        (_broken(("units", "command_mps"), "km/h"), "command_mps='km/h' must be 'm/s'"),
        (_broken(("format_version",), 2), "format_version"),
        (_broken(("grade_deg",), [-20.0, 5.0, 15.0, 33.0]), "grade_deg: must include 0"),
        (_broken(("grade_deg",), [-10.0, 0.0, 15.0, 33.0]), "grade_deg: must reach -20° downhill"),
        (_broken(("grade_deg",), [-20.0, 0.0, 33.0, 15.0]), "grade_deg"),
        (_broken(("speed_ratio", 2, 0, 0), 0.999), "speed_ratio: rises uphill"),
        (_broken(("stopped", 1, 1, 0), True), "stopped: stalled at grade 0"),
        (_broken(("slip", 1, 1, 0), 1.5), "slip[1, 1, 0]"),
        (_broken(("fuel_per_m_pct", 1, 0, 0), math.nan), "fuel_per_m_pct[1, 0, 0]"),
        (_broken(("drift_mps",), [[[0.0]]]), "drift_mps: shape"),
        (_broken(("units", "yaw_command_rps"), "deg/s"), "yaw_command_rps='deg/s'"),
        (_broken(("yaw_rate_ratio", 1, 0), -0.1), "yaw_rate_ratio[1, 0]"),
        (_broken(("yaw_command_rps",), [0.8, 0.2]), "yaw_command_rps"),
    ],
)
def test_bad_tables_are_refused_naming_the_field(data, field):
    with pytest.raises(ConfigError, match="mobility table") as exc:
        parse_table(data)
    assert field in str(exc.value)


def test_a_table_that_stops_short_of_the_gradeability_is_refused():
    d = _small()
    for name in FIELDS:  # drop the stalled 33-degree row: no grade past the gradeability
        d[name] = d[name][:3]
    d["grade_deg"] = d["grade_deg"][:3]
    with pytest.raises(ConfigError, match="grade_deg: the steepest grade 15"):
        parse_table(d)


def test_missing_units_and_bad_files_are_named(tmp_path):
    d = _small()
    del d["units"]["slip"]
    with pytest.raises(ConfigError, match="units: slip is missing"):
        parse_table(d)
    with pytest.raises(ConfigError, match="does not exist"):
        load_table(tmp_path / "none.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("grade_deg = [")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_table(bad)


def test_write_and_load_round_trip(tmp_path):
    t = parse_table(_small())
    back = load_table(t.write(tmp_path / "m.toml"))
    assert back.array("speed_ratio").tolist() == t.array("speed_ratio").tolist()
    assert np.isnan(back.array("fuel_per_m_pct")[3]).all()


@pytest.fixture(scope="module")
def shipped():
    return load_table()


def test_the_shipped_table_is_packaged_and_reaches_past_the_gradeability(shipped):
    assert default_table_path().name == "mobility.toml"
    raw = tomllib.loads(default_table_path().read_text())
    assert raw["format_version"] == 1
    # the vehicle's gradeability is 31.0 deg (models/tracked_vehicle/README.md): the table
    # drives 29 deg up the fall line at every command and stalls by 33 deg
    g = list(shipped.grade_deg)
    stopped = shipped.array("stopped")
    assert not stopped[g.index(29.0), 0, :].any()
    assert stopped[g.index(33.0), 0, :].all()
    assert 29.0 < shipped.gradeability_deg() <= 33.0
    # downhill the velocity servo holds the command; flat ground is driven at it
    flat = shipped.array("speed_ratio")[g.index(0.0), 0, :]
    assert np.all(flat > 0.95) and np.all(flat < 1.02)


@pytest.mark.parametrize(("grade", "command"), [(0.0, 3.0), (15.0, 5.0), (33.0, 3.0)])
def test_the_shipped_table_reproduces_on_a_quick_grid(shipped, grade, command):
    cell = measure_cell(grade, 0.0, command)
    i = list(shipped.grade_deg).index(grade)
    m = list(shipped.command_mps).index(command)
    assert cell["stopped"] == bool(shipped.stopped[i][0][m])
    if not cell["stopped"]:
        assert cell["speed_ratio"] == pytest.approx(shipped.speed_ratio[i][0][m], abs=0.02)
        assert cell["fuel_per_m_pct"] == pytest.approx(shipped.fuel_per_m_pct[i][0][m], rel=0.02)


def test_the_shipped_turning_table_reproduces(shipped):
    from mjtestbed.physics.characterize import measure_turn

    turn = measure_turn(3.0, 0.8)
    i, j = list(shipped.turn_speed_mps).index(3.0), list(shipped.yaw_command_rps).index(0.8)
    assert turn["yaw_rate_ratio"] == pytest.approx(shipped.yaw_rate_ratio[i][j], abs=0.01)
    assert turn["yaw_rate_ratio"] < 0.6  # skid steering turns at about half the command


def test_calibration_factors_are_checked_and_say_their_seeds(shipped):
    assert "2028" in shipped.calibration["seeds"] and "2026" in shipped.calibration["seeds"]
    with pytest.raises(ConfigError, match=r"calibration: side_slope_scale=3\.0 must be"):
        parse_table({**_small(), "calibration": {"side_slope_scale": 3.0}})
    with pytest.raises(ConfigError, match="calibration: fudge is unknown"):
        parse_table({**_small(), "calibration": {"fudge": 1.0}})
