"""Fuel on soil: eq. 5's bracket gains the soil's ΔR/R_firm; 0 is the paper's burn exactly."""

from __future__ import annotations

import numpy as np
import pytest

from mjtestbed.errors import ConfigError
from mjtestbed.logistics import LogisticsConfig, LogisticsManager, consumption


def test_the_soil_term_adds_to_eq5s_bracket_and_zero_is_eq5():
    paper = consumption(0.01, 3.0, 12.0)
    assert consumption(0.01, 3.0, 12.0, soil_term=0.0) == paper
    assert consumption(0.01, 3.0, 12.0, soil_term=0.7) == pytest.approx(0.01 * 3.0 * (1.4 + 0.7))
    assert consumption(0.01, 0.0, 12.0, soil_term=0.7, idle_burn=0.2) == 0.2
    with pytest.raises(ConfigError, match=r"soil_term=-0\.1 is below 0\.0"):
        consumption(0.01, 3.0, 12.0, soil_term=-0.1)


@pytest.mark.parametrize("profile", ["tracked_diesel", "hybrid_electric"])
def test_the_manager_burns_the_soil_term_on_both_paths(profile):
    def run(soil):
        lm = LogisticsManager(LogisticsConfig(r_base=0.01, profile=profile))
        for eid in ("a", "b"):
            lm.add_entity(eid)
        speed, slope = np.array([3.0, 2.0]), np.array([5.0, 20.0])
        lm.tick_arrays(1, speed, slope, soil_term=soil)
        return [lm.fuel_pct(e) for e in ("a", "b")]

    assert run(None) == run(np.zeros(2))
    fuel = run(np.array([0.0, 0.5]))
    assert fuel[0] == run(None)[0] and fuel[1] < run(None)[1]
    extra = consumption(0.01, 2.0, 20.0, profile, soil_term=0.5) - consumption(
        0.01, 2.0, 20.0, profile
    )
    assert run(None)[1] - fuel[1] == pytest.approx(extra, rel=1e-9)
    with pytest.raises(ConfigError, match="soil_term has shape"):
        run(np.array([0.0, -1.0]))
