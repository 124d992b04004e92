"""Crossing trials: a saturated fat-clay band (NO_GO) stops the vehicle, the same band dry or soft
(GO) is crossed, on both backends."""

from __future__ import annotations

import pytest

from mjtestbed.experiments.soil_crossing import crossing_trials, judged, main


@pytest.mark.parametrize(("physics", "trials"), [("kinematic", 3), ("mujoco", 1)])
def test_a_no_go_band_stops_the_vehicle_and_a_go_band_does_not(physics, trials):
    rows = {r["moisture"]: r for r in crossing_trials(trials, physics=physics)}
    assert rows["saturated"]["band_class"] == "NO_GO" and rows["saturated"]["stopped"] == trials
    assert all(40.0 <= x <= 55.0 for x in rows["saturated"]["stopped_at_m"])  # in the band
    for state in ("dry", "w = 0.9"):
        assert rows[state]["band_class"] != "NO_GO" and rows[state]["crossed"] == trials
    assert judged(list(rows.values()))
    rows["saturated"]["stopped_share"] = 0.9
    assert not judged(list(rows.values()))  # a NO_GO band crossed in 1 of 10 misses the goal


def test_bad_arguments_are_one_line(capsys):
    assert main(["--trials", "0"]) == 2
    assert capsys.readouterr().err.count("\n") == 1
