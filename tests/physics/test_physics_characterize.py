"""The vehicle on characterisation planes: what the classes call traversable is drivable."""

from __future__ import annotations

import math

import pytest

from mjtestbed.physics import VehicleConfig
from mjtestbed.physics.characterize import drive_on_plane, hold_on_plane, plane_heightmap

THETA_MAX = 30.0
HEADINGS = (0.0, 30.0, 45.0, 60.0, 90.0, 120.0, 150.0, 180.0)


def test_default_friction_angle_is_two_degrees_above_slope_max():
    v = VehicleConfig()
    assert v.friction_angle_deg == pytest.approx(THETA_MAX + 2.0)
    assert v.friction == pytest.approx(math.tan(math.radians(32.0)))
    assert VehicleConfig(traction_margin_deg=0.0).friction == pytest.approx(
        math.tan(math.radians(THETA_MAX))
    )


@pytest.mark.parametrize("heading", HEADINGS)
def test_plane_one_degree_below_slope_max_is_driven_at_every_heading(heading):
    run = drive_on_plane(THETA_MAX - 1.0, heading, speed_mps=3.0, duration_s=8.0)
    assert not run.stopped, run
    assert run.progress_m > 0.25 * 24.0
    assert run.drift_m < 2.0  # it holds the line across the slope
    assert not run.tipped and run.hull_contacts == 0


def test_plane_two_degrees_above_slope_max_is_not_climbed():
    run = drive_on_plane(THETA_MAX + 2.0, 0.0, speed_mps=3.0, duration_s=8.0)
    assert run.stopped and run.cause == "traction"
    assert run.progress_m < 1.0  # the tracks spin; it slides back or stands
    assert run.mean_slip > 0.8


def test_without_the_margin_a_diagonal_at_slope_max_minus_one_is_lost():
    # The defect of issue 20: with μ = tan θ_max the vehicle cannot hold a diagonal line on a
    # 29° plane the classes call traversable (gradeability 29.1° up the fall line).
    old = VehicleConfig(traction_margin_deg=0.0)
    run = drive_on_plane(THETA_MAX - 1.0, 45.0, vehicle=old, speed_mps=3.0, duration_s=8.0)
    assert run.stopped and run.cause in ("side_slip", "traction")


def test_braked_vehicle_holds_a_side_slope_at_slope_max_and_slides_far_above():
    assert not hold_on_plane(THETA_MAX, 90.0).stopped
    slide = hold_on_plane(40.0, 90.0)
    assert slide.stopped and slide.cause == "side_slip" and slide.skid_m > 0.5


def test_plane_heightmap_is_square_and_exact():
    hm = plane_heightmap(20.0, size_m=10.0)
    assert hm.shape == (11, 11)
    assert float(hm.elevation_m[0, 10] - hm.elevation_m[0, 0]) == pytest.approx(
        10.0 * math.tan(math.radians(20.0)), rel=1e-6
    )


def test_characterize_cli_names_a_bad_margin():
    import os
    import subprocess
    import sys

    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "mjtestbed",
            "vehicle",
            "characterize",
            "--traction-margin-deg",
            "-1",
        ],
        capture_output=True,
        text=True,
        env={**os.environ, "MUJOCO_GL": "disable"},
        timeout=120,
    )
    assert p.returncode == 2 and "--traction-margin-deg=-1.0" in p.stderr
    assert "Traceback" not in p.stderr
