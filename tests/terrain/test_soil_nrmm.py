"""The NRMM relations at tabulated points, and the tracked vehicle's figures from its model."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from mjtestbed.paths import data_dir
from mjtestbed.physics.config import VehicleConfig
from mjtestbed.terrain.soil import nrmm


def test_vci_at_the_published_check_point():
    # Rula & Nuttall's tracked VCI relations: the published check MI 98.59 -> 26.34, 60.48.
    assert nrmm.vci1(98.59) == pytest.approx(26.34, abs=0.01)
    assert nrmm.vci50(98.59) == pytest.approx(60.48, abs=0.01)
    # and the formulas themselves at other points
    assert nrmm.vci1(0.0) == pytest.approx(7.0 - 39.2 / 5.6)
    assert nrmm.vci50(50.0) == pytest.approx(19.27 + 21.5 - 125.79 / 57.08)


# (excess psi, ground pressure psi, D/W) computed by hand from D/W = t - sqrt(t^2 - c x)
PULL_POINTS = [
    (0.0, 7.0, 0.0),
    (10.0, 7.0, 0.847 - math.sqrt(0.847**2 - 0.526)),  # high pressure: a .455 b .0392 c .0526
    (25.0, 7.0, 1.435 - math.sqrt(1.435**2 - 1.315)),
    (10.0, 3.0, 1.007 - math.sqrt(1.007**2 - 0.702)),  # low pressure: a .544 b .0463 c .0702
]


@pytest.mark.parametrize(("x", "cp", "expected"), PULL_POINTS)
def test_pull_coefficient_at_tabulated_points(x, cp, expected):
    assert float(nrmm.pull_coefficient(x, cp)) == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize(
    ("x", "expected"),
    [(0.0, 0.045 + 2.3075 / 6.5), (10.0, 0.045 + 2.3075 / 16.5), (93.5, 0.068075)],
)
def test_motion_resistance_at_tabulated_points(x, expected):
    assert float(nrmm.motion_resistance_coefficient(x)) == pytest.approx(expected, abs=1e-12)
    # on a slope it acts on the normal load W cos θ
    assert float(nrmm.motion_resistance_coefficient(x, 20.0)) == pytest.approx(
        expected * math.cos(math.radians(20.0))
    )


def test_pull_rises_with_excess_and_falls_with_slope():
    x = np.linspace(0.0, 200.0, 401)
    dw = nrmm.pull_coefficient(x, 7.3)
    assert np.all(np.diff(dw) > 0) and dw[-1] < 0.0526 / (2 * 0.0392)
    r = nrmm.motion_resistance_coefficient(x)
    assert np.all(np.diff(r) < 0)
    net = nrmm.drawbar_pull_coefficient(20.0, np.array([0.0, 10.0, 20.0]), 7.3)
    assert np.all(np.diff(net) < 0)
    # below the VCI the vehicle is immobilised
    assert float(nrmm.pull_coefficient(-5.0, 7.3)) == 0.0


@pytest.mark.parametrize("x", [0.5, 3.0, 10.0, 20.0, 40.0])
def test_gradeability_is_where_the_net_pull_vanishes(x):
    g = float(nrmm.gradeability_deg(x, 7.3))
    assert float(nrmm.drawbar_pull_coefficient(x, g, 7.3)) == pytest.approx(0.0, abs=1e-12)
    assert float(nrmm.required_excess(math.tan(math.radians(g)), 7.3)) == pytest.approx(x)
    assert float(nrmm.gradeability_deg(x, 7.3, firm_limit_deg=5.0)) == min(g, 5.0)
    # no soil carries the vehicle above the curve's limit atan(c / 2b)
    assert np.isinf(nrmm.required_excess(0.0526 / (2 * 0.0392) + 1e-9, 7.3))


def test_tracked_vehicle_mobility_index_from_its_inputs():
    f = nrmm.tracked_vehicle_figures()
    w_lb = 11000.0 / 0.45359237
    cpf = w_lb / (2 * (2.8 / 0.0254) * (0.381 / 0.0254))  # 7.333 psi
    bf = (w_lb / 10) / (10 * 0.05806 / 0.0254**2)
    cf = 0.45 / 0.0254 / 10
    mi = cpf / (0.381 / 0.0254 / 100) + bf - cf  # WF 1, GF 1, EF 1 (17.7 hp/ton), TrF 1
    assert f.index.mi == pytest.approx(mi)
    assert f.index.mi == pytest.approx(49.81, abs=0.01)
    assert f.vci1 == pytest.approx(16.25, abs=0.01)
    assert f.vci50 == pytest.approx(38.48, abs=0.01)
    assert f.contact_pressure_psi == pytest.approx(cpf)


def test_nrmm_inputs_agree_with_the_vehicle_model():
    v = nrmm.load_nrmm_vehicle()
    assert v.mass_kg == VehicleConfig().mass_kg
    root = ET.parse(data_dir("models") / "tracked_vehicle" / "vehicle.xml").getroot()
    wheels = [b for b in root.iter("body") if "_wheel_" in b.get("name", "")]
    assert len(wheels) == v.road_wheels
    xs = [float(b.get("pos").split()[0]) for b in wheels]
    assert max(xs) - min(xs) == pytest.approx(v.track_length_on_ground_m)


def test_bad_nrmm_file_names_the_field(tmp_path):
    p = tmp_path / "v.toml"
    p.write_text("[values]\nmass_kg = -1.0\n")
    with pytest.raises(nrmm.ConfigError, match="mass_kg"):
        nrmm.load_nrmm_vehicle(p)
