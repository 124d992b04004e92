"""The kinematic vehicle on soil: firm soil is the paper's vehicle, RCI < VCI1 bogs it, the
climb stalls at the soil's gradeability, and update_soil swaps the soil mid-drive."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from mjtestbed.errors import ConfigError
from mjtestbed.experiments.soil_gradeability import climbs, soil_ramp, uniform_soil
from mjtestbed.kernel.backends import KinematicBackend
from mjtestbed.terrain.analysis import analyze
from mjtestbed.terrain.presets import generate_preset
from mjtestbed.terrain.soil import analyze_soil, load_soil_table
from mjtestbed.terrain.soil.traction import SoilTraction

TABLE = load_soil_table()


def _drive(backend, ticks=120, cmd=(3.0, 0.1), start=(40.0, 40.0, 0.3)):
    backend.reset([start])
    return [backend.step([cmd])[0] for _ in range(ticks)]


@pytest.mark.parametrize("model", ["table", "linear"])
def test_firm_soil_drives_exactly_as_no_soil(model):
    hm = generate_preset("rolling", seed=3, size=96)
    plain = analyze(hm)
    rock = analyze_soil(plain, uniform_soil(hm, TABLE, "rock", 1.0))
    a = _drive(KinematicBackend(plain, 0.1, model=model))
    b = _drive(KinematicBackend(rock, 0.1, model=model))
    assert a == b  # every float


def test_rci_below_vci1_bogs_the_vehicle():
    analysis = soil_ramp(0.0, TABLE, "CH", 1.0)  # saturated fat clay: RCI 15 < VCI1 16.25
    b = KinematicBackend(analysis, 0.1)
    b.reset([(20.0, 8.0, 0.0)])
    states = [b.step([(3.0, 0.0)])[0] for _ in range(40)]
    assert all(s.speed_mps == 0.0 for s in states)
    assert states[-1].immobilised and states[-1].slip_left == 1.0
    assert b._soil.why_stopped(8, 20, 0.0).startswith("bogged: RCI 15.0 < VCI1 16.25 psi")


def test_soft_soil_slows_the_vehicle_on_the_level():
    def drive(soil):
        b = KinematicBackend(soil_ramp(0.0, TABLE, soil, 1.0), 0.1)
        return _drive(b, 100, (3.0, 0.0), (10.0, 8.0, 0.0))

    firm, silt = drive("rock"), drive("ML")
    assert 0.9 * firm[-1].speed_mps < silt[-1].speed_mps < firm[-1].speed_mps


@pytest.mark.parametrize(("soil", "wetness"), [("ML", 1.0), ("CL", 1.0), ("CH", 0.9)])
def test_the_climb_stalls_just_above_the_soils_gradeability(soil, wetness):
    analysis = soil_ramp(10.0, TABLE, soil, wetness)
    limit = SoilTraction.of(analysis).gradeability_deg(0, 0)
    assert 0.0 < limit < 30.0
    assert climbs(limit, TABLE, soil, wetness)
    assert not climbs(limit + 2.0, TABLE, soil, wetness)


def test_update_soil_reads_the_new_soil_and_names_a_bad_analysis():
    dry = soil_ramp(24.0, TABLE, "ML", 0.0)
    wet = soil_ramp(24.0, TABLE, "ML", 1.0)  # gradeability 20.3°: it stalls on 24°
    b = KinematicBackend(dry, 0.1)
    b.reset([(20.0, 8.0, 0.0)])
    x0 = b.step([(3.0, 0.0)])[0].position_m[0]
    up = [b.step([(3.0, 0.0)])[0] for _ in range(50)]
    assert up[-1].position_m[0] - x0 > 8.0 and not b._soil.soft.any()
    b.update_soil(wet)
    back = [b.step([(3.0, 0.0)])[0] for _ in range(150)]
    assert back[-1].position_m[0] < up[-1].position_m[0]  # slides back on the wet silt
    b.update_soil(analyze(wet.heightmap))  # rain gone from the model: the paper's vehicle
    assert b._soil is None
    with pytest.raises(ConfigError, match=r"update_soil: analysis\.shape"):
        b.update_soil(analyze(generate_preset("rolling", seed=3, size=32)))


def test_the_equivalent_grade_is_the_firm_one_where_the_soil_is_firm():
    soil = SoilTraction.of(soil_ramp(10.0, TABLE, "CL", 1.0))
    assert soil.soft.all() and not soil.bogged(0, 0)
    limit = soil.gradeability_deg(0, 0)
    assert soil.equivalent_grade_deg(0, 0, limit) == pytest.approx(30.0)
    assert math.isclose(soil.burn_term[0, 0], soil.extra_resistance[0, 0] / 0.1156, rel_tol=1e-2)
    assert np.all(soil.extra_resistance > 0.0)


def test_the_episode_burns_the_soil_under_the_vehicle_and_names_a_bog():
    from mjtestbed.kernel import EnvironmentLogicKernel, load_config
    from mjtestbed.logistics import consumption

    wet = {"climate": "wet", "rain_mm_h": 10.0, "rain_h": 8.0}
    cfg = load_config(None).override({"backend": "kinematic", "terrain.soil": wet})
    k = EnvironmentLogicKernel(cfg, 4)
    k.reset()
    assert k.soil is k.backend._soil  # one traction, shared
    lc, soft = cfg.logistics, 0
    for _ in range(40):
        fuel = k.logistics.fuel_pct(k.units[0].id)
        rec = k.step()
        st = rec.states[k.units[0].id]
        r, c = k._soil_grid.rc_clamped(*st.position_m[:2])
        term = float(k.soil.burn_term[r, c])
        soft += term > 0.0
        leak = k.constraints.table.fuel_leak_pct_per_tick
        idle = lc.idle_burn_pct_per_tick
        want = consumption(
            lc.r_base,
            st.speed_mps,
            st.slope_deg,
            lc.profile,
            soc_pct=fuel,
            idle_burn=idle,
            soil_term=term,
        )
        assert rec.burn_pct == pytest.approx(want + leak, rel=1e-12, abs=1e-15)
    assert soft > 0  # the route crosses soft soil
    r, c = np.argwhere(k.soil.rci < k.soil.vci1)[0]
    hm = k.scenario.heightmap
    x, y = hm.rc_to_xy(r, c)
    bog = replace(st, position_m=(float(x), float(y), 0.0))
    assert k._soil_why(bog).startswith(", bogged: RCI ")
    k.close()


def test_the_gradeability_table_prints_and_names_bad_options(capsys):
    from mjtestbed.experiments.soil_gradeability import main

    assert main(["--soil", "CH", "--moisture", "0.9,1", "--no-fuel"]) == 0
    out = capsys.readouterr().out
    assert "| CH | w = 0.9 | 19 | 8.4° | 9.22° | +0.8° |" in out
    assert "| CH | saturated | 15 | NO_GO (RCI < VCI1) | 0.00° | bogged |" in out
    assert main(["--soil", "XX"]) == 2
    assert "error: soil='XX' is not one of rock" in capsys.readouterr().err


def test_a_driver_straight_across_wet_clay_bogs_and_says_so():
    from mjtestbed.kernel import load_config, run_episode

    soil = {"climate": "wet", "rain_mm_h": 15.0, "rain_h": 12.0}
    cfg = load_config(None).override(
        {"backend": "kinematic", "sut": "direct", "terrain.soil": soil}
    )
    r = run_episode(cfg, 1).to_dict()  # docs/soil.md, "In an episode"
    assert r["outcome"] == "IMMOBILIZED"
    assert r["reason"] == "immobilised at tick 211, bogged: RCI 15.3 < VCI1 16.25 psi"
