"""Energy consumption (paper eq. 5) and the powertrain profiles."""

import itertools
import math

import pytest

from mjtestbed.errors import ConfigError
from mjtestbed.logistics import consumption, get_profile, list_profiles


def test_tracked_diesel_is_the_paper_formula_and_doubles_at_30_deg():
    flat = consumption(0.02, 5.0, 0.0)
    assert flat == pytest.approx(0.02 * 5.0)
    assert consumption(0.02, 5.0, 30.0) == pytest.approx(2.0 * flat)
    assert consumption(0.02, 5.0, 15.0, "tracked_diesel") == pytest.approx(1.5 * flat)


@pytest.mark.parametrize("profile", ["tracked_diesel", "wheeled_diesel", "hybrid_electric"])
@pytest.mark.parametrize("slope", [0.0, 12.0, 30.0, -25.0, 89.0])
def test_zero_speed_burns_nothing(profile, slope):
    assert consumption(0.05, 0.0, slope, profile, soc_pct=5.0) == 0.0


@pytest.mark.parametrize("profile", ["tracked_diesel", "wheeled_diesel", "hybrid_electric"])
def test_backwards_and_downhill_never_return_fuel(profile):
    forward_up = consumption(0.01, 4.0, 20.0, profile)
    assert consumption(0.01, -4.0, 20.0, profile) == pytest.approx(forward_up)
    assert consumption(0.01, -4.0, -20.0, profile) == pytest.approx(forward_up)
    assert consumption(0.01, 4.0, -20.0, profile) >= consumption(0.01, 4.0, 0.0, profile) > 0.0


def test_wheeled_diesel_is_cheaper_flat_and_doubles_at_21_deg():
    flat_w = consumption(1.0, 1.0, 0.0, "wheeled_diesel")
    assert flat_w == pytest.approx(0.7 * consumption(1.0, 1.0, 0.0))
    assert consumption(1.0, 1.0, 21.0, "wheeled_diesel") == pytest.approx(2.0 * flat_w)
    # Same grade work per degree as the tracked profile (same mass).
    w_slope = consumption(1.0, 1.0, 10.0, "wheeled_diesel") - flat_w
    t_slope = consumption(1.0, 1.0, 10.0) - consumption(1.0, 1.0, 0.0)
    assert w_slope == pytest.approx(t_slope)


def test_hybrid_discharge_rises_as_state_of_charge_falls():
    prof = get_profile("hybrid_electric")
    socs = [100.0, 80.0, 30.0, 20.0, 15.0, 10.0, 5.0, 0.0]
    burns = [consumption(1.0, 1.0, 0.0, prof, soc_pct=s) for s in socs]
    assert all(b2 >= b1 for b1, b2 in itertools.pairwise(burns))
    assert burns[0] == pytest.approx(0.85)
    assert burns[3] == pytest.approx(0.85 * 1.1)
    assert burns[-1] == pytest.approx(0.85 * 1.5)
    assert prof.soc_factor(15.0) == pytest.approx(1.175)


def test_idle_burn_is_added_every_tick_and_profiles_are_listed():
    assert consumption(0.01, 0.0, 0.0, idle_burn=0.003) == pytest.approx(0.003)
    assert consumption(0.01, 2.0, 0.0, idle_burn=0.003) == pytest.approx(0.023)
    assert set(list_profiles()) == {"tracked_diesel", "wheeled_diesel", "hybrid_electric"}
    for name in list_profiles():
        assert get_profile(name).description


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ((-0.1, 1.0, 0.0), "r_base=-0.1 is below 0.0"),
        ((0.1, math.nan, 0.0), "speed_mps=nan is not a finite number"),
        ((0.1, 1.0, math.inf), "slope_deg=inf is not a finite number"),
    ],
)
def test_bad_inputs_raise_naming_the_field(args, match):
    with pytest.raises(ConfigError, match=match):
        consumption(*args)


def test_unknown_profile_is_a_config_error():
    with pytest.raises(ConfigError, match="profile='diesel_hovercraft' is not one of"):
        consumption(0.1, 1.0, 0.0, "diesel_hovercraft")
