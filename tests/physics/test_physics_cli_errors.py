"""`mjtestbed scene export` and `mjtestbed vehicle` refuse bad flags with one line naming the
flag and the rule (never a pydantic traceback), and nothing is written."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from mjtestbed.cli.options import model_from_flags, positive_flag
from mjtestbed.errors import ConfigError
from mjtestbed.physics import PhysicsConfig, VehicleConfig


def _fails(*args: str) -> str:
    proc = subprocess.run(
        [sys.executable, "-m", "mjtestbed", *args], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr and "ValidationError" not in proc.stderr, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    return lines[0]


@pytest.mark.parametrize(
    ("flags", "expected"),
    [
        (["--physics-cell", "0"], "--physics-cell=0 must be a finite length > 0 m"),
        (["--physics-cell", "-0.5"], "--physics-cell=-0.5 must be a finite length > 0 m"),
        (["--cell-size", "-1"], "--cell-size=-1 must be a finite length > 0 m"),
        (["--slope-max-deg", "80"], "--slope-max-deg=80.0: Input should be less than 75"),
    ],
)
def test_scene_export_bad_flags_name_the_flag(tmp_path: Path, flags: list[str], expected: str):
    out = tmp_path / "d"
    line = _fails(
        "scene", "export", "--preset", "rolling", "--size", "20", *flags, "--out", str(out)
    )
    assert expected in line
    assert not out.exists()


def test_scene_export_of_an_unreadable_file_names_it(tmp_path: Path):
    (tmp_path / "garbage.png").write_bytes(b"not a png")
    line = _fails("scene", "export", str(tmp_path / "garbage.png"), "--out", str(tmp_path / "d"))
    assert "garbage.png is not a readable PNG image" in line


def test_vehicle_slope_max_out_of_range_names_the_flag():
    line = _fails("vehicle", "climb", "--slope-deg", "10", "--slope-max-deg", "90")
    assert "--slope-max-deg=90.0: Input should be less than 75" in line


def test_model_from_flags_and_positive_flag():
    cfg = model_from_flags(PhysicsConfig, {"physics_cell_size_m": 0.4}, {})
    assert cfg.physics_cell_size_m == 0.4
    with pytest.raises(ConfigError, match=r"^--physics-cell=0\.0: Input should be greater than 0"):
        model_from_flags(
            PhysicsConfig, {"physics_cell_size_m": 0.0}, {"physics_cell_size_m": "--physics-cell"}
        )
    with pytest.raises(ConfigError, match=r"^mass_kg=1\.0: Input should be greater than 2000"):
        model_from_flags(VehicleConfig, {"mass_kg": 1.0}, {})
    assert positive_flag(None, "--x") is None and positive_flag(0.25, "--x") == 0.25
    with pytest.raises(ConfigError, match=r"--x=inf must be a finite length > 0 m"):
        positive_flag(float("inf"), "--x")


def test_vehicle_config_file_errors_name_each_field_and_value(tmp_path: Path):
    path = tmp_path / "platform.toml"
    path.write_text("[vehicle]\nwheels = 6\nslope_max_deg = -5.0\n")
    line = _fails("vehicle", "climb", "--slope-deg", "5", "--config", str(path))
    assert "platform.toml [vehicle]: slope_max_deg=-5.0: Input should be greater than 0" in line
    assert "wheels=6: Extra inputs are not permitted" in line
