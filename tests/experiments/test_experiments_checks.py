"""Shape checks and the MuJoCo spawn probe on analytic terrain."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mjtestbed.errors import ConfigError
from mjtestbed.experiments.config import PhysicsCheckConfig, parse_experiment_config
from mjtestbed.experiments.episodes import summarise_condition
from mjtestbed.experiments.probe import probe_spawn, uphill_heading_rad
from mjtestbed.experiments.stats import binomial_check, monotone, service_share_checks, trend
from mjtestbed.terrain.heightmap import Heightmap


def test_binomial_check_brackets_the_configured_probability():
    inside = binomial_check(60, 100, 0.6)
    assert inside["inside"] and inside["ci_low"] < 0.6 < inside["ci_high"]
    assert inside["p_value"] == pytest.approx(1.0, abs=0.1)
    outside = binomial_check(75, 100, 0.6)
    assert not outside["inside"] and outside["p_value"] < 0.01
    assert binomial_check(0, 0, 0.3)["inside"]  # no trials: nothing to reject


def test_service_shares_follow_eq6():
    ok = service_share_checks({"success": 61, "denial": 19, "latency": 20}, 0.4)
    assert ok["requests"] == 100 and ok["all_inside"]
    assert ok["denial"]["expected"] == pytest.approx(0.2)
    bad = service_share_checks({"success": 90, "denial": 5, "latency": 5}, 0.4)
    assert not bad["all_inside"]
    assert service_share_checks({"success": 50, "denial": 0, "latency": 0}, 0.0)["all_inside"]


def test_monotone_and_trend():
    assert monotone([1.0, 0.9, 0.9, 0.7], increasing=False)
    assert not monotone([1.0, 0.9, 0.9, 0.7], increasing=False, strict=True)
    assert not monotone([0.96, 0.97], increasing=False)
    tr = trend([0, 1, 2, 3], [1.0, 0.9, 0.95, 0.7])
    assert tr["kendall_tau"] < 0 and tr["reversals"] == [[1, 2, 0.9, 0.95]]


def test_condition_summary_counts_the_paper_figures():
    runs = [
        {
            "outcome": "COMPLETED",
            "ticks": 300,
            "fuel_on_arrival_pct": 50.0,
            "service": {"success": 2, "denial": 0, "latency": 0},
            "service_sequence": ["success"] * 2,
        },
        {
            "outcome": "STARVED",
            "ticks": 100,
            "fuel_on_arrival_pct": None,
            "service": {"success": 0, "denial": 1, "latency": 0},
            "service_sequence": ["denial"],
        },
        {
            "outcome": "STARVED",
            "ticks": 200,
            "fuel_on_arrival_pct": None,
            "service": {"success": 1, "denial": 1, "latency": 0},
            "service_sequence": ["success", "denial"],
        },
        {
            "outcome": "COMPLETED",
            "ticks": 250,
            "fuel_on_arrival_pct": 30.0,
            "service": {"success": 0, "denial": 0, "latency": 1},
            "service_sequence": ["latency"],
        },
    ]
    s = summarise_condition(runs, 0.4)
    assert s["runs"] == 4 and s["completion_rate"] == 0.5 and s["starvations"] == 2
    assert s["mttf_ticks"] == 150.0  # mean ticks of the failed runs
    assert s["mean_fuel_on_arrival"] == 40.0  # completed runs only
    assert s["service"] == {"success": 3, "denial": 2, "latency": 1}
    assert s["first_service"] == {"success": 2, "denial": 1, "latency": 1}
    assert s["first_service_check"]["requests"] == 4


def _plane(slope_deg: float, size: int = 64) -> Heightmap:
    """A plane rising to the north at ``slope_deg`` (1 m cells, row 0 north)."""
    y = np.arange(size, dtype=np.float64)[::-1]  # row 0 is the north edge, y = size - 1
    elev = np.repeat((y * math.tan(math.radians(slope_deg)))[:, None], size, axis=1)
    return Heightmap.from_array(elev.astype(np.float32), 1.0)


CHECK = PhysicsCheckConfig(patch_m=40.0, cell_size_m=0.5, hold_s=2.0, drive_s=3.0)


def test_uphill_heading_points_north_on_a_north_facing_plane():
    assert uphill_heading_rad(_plane(20.0), 32.0, 32.0) == pytest.approx(math.pi / 2, abs=1e-6)


def test_probe_holds_and_climbs_below_theta_max_and_slides_above():
    gentle = probe_spawn(_plane(15.0), 32.0, 32.0, slope_max_deg=30.0, check=CHECK)
    assert not gentle["failed"], gentle
    assert gentle["climb_m"] > 3.0 and gentle["skid_m"] < 0.5
    steep = probe_spawn(_plane(40.0), 32.0, 32.0, slope_max_deg=30.0, check=CHECK)
    assert steep["failed"] and steep["slid"], steep


def test_experiment_configs_ship_and_validate():
    from mjtestbed.experiments.config import load_experiment_config

    a = load_experiment_config("a")
    assert a.runs == 1000 and a.terrain.preset == "high_relief"
    b = load_experiment_config("b")
    assert [c.interdiction_rate for c in b.conditions] == [0.0, 0.4] and b.sut == "greedy"
    s = load_experiment_config("sensitivity")
    assert s.interdiction_rate == (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6)
    assert set(s.suts) == {"greedy", "risk_aware"}
    with pytest.raises(ConfigError, match="runs"):
        parse_experiment_config("b", {"runs": 0})
