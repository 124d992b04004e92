"""Unreadable inputs and bad lengths as a user meets them: one clear line, exit 2, no traceback;
and ``--resample`` gives the documented cell size (whole cells tiling the same extent)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mjtestbed.errors import TerrainError
from mjtestbed.terrain.heightmap import Heightmap
from mjtestbed.terrain.io import read_heightmap, write_heightmap


def _terrain(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "mjtestbed", "terrain", *args],
        capture_output=True,
        text=True,
        timeout=120,
    )


def _fails(*args: str) -> str:
    proc = _terrain(*args)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    return lines[0]


def _garbage(tmp_path: Path) -> dict[str, Path]:
    """Unreadable files of every input kind, and a directory."""
    rng = np.random.default_rng(0)
    hm = Heightmap.from_array(rng.random((40, 40)).astype(np.float32), 1.0)
    write_heightmap(hm, tmp_path / "ok.png")
    write_heightmap(hm, tmp_path / "ok.tif")
    np.save(tmp_path / "ok.npy", hm.elevation_m)
    paths = {}
    for suffix in ("png", "tif", "hgt", "dt1", "npy"):
        paths[f"garbage.{suffix}"] = tmp_path / f"garbage.{suffix}"
        paths[f"garbage.{suffix}"].write_bytes(b"this is not a heightmap\n")
    for name in ("ok.png", "ok.tif", "ok.npy"):
        data = (tmp_path / name).read_bytes()
        paths[f"trunc_{name}"] = tmp_path / f"trunc_{name}"
        paths[f"trunc_{name}"].write_bytes(data[: len(data) // 2])
    (tmp_path / "trunc_ok.png.json").write_text((tmp_path / "ok.png.json").read_text())
    paths["objects.npy"] = tmp_path / "objects.npy"
    np.save(paths["objects.npy"], np.array([{"a": 1}], dtype=object), allow_pickle=True)
    paths["folder.tif"] = tmp_path / "folder.tif"
    paths["folder.tif"].mkdir()
    return paths


EXPECTED = {
    "garbage.png": "garbage.png is not a readable PNG image",
    "garbage.tif": "cannot read garbage.tif as a GeoTIFF",
    "garbage.hgt": "cannot read garbage.hgt as a DEM raster",
    "garbage.dt1": "cannot read garbage.dt1 as a DEM raster",
    "garbage.npy": "garbage.npy is not a NumPy .npy file",
    "trunc_ok.png": "trunc_ok.png is not a readable PNG image",
    "trunc_ok.tif": "trunc_ok.tif",
    "trunc_ok.npy": "trunc_ok.npy is not a readable .npy array",
    "objects.npy": "objects.npy holds Python objects",
    "folder.tif": "is a directory, not a file",
}


def test_unreadable_inputs_raise_terrain_error_naming_the_file(tmp_path: Path):
    for name, path in _garbage(tmp_path).items():
        with pytest.raises(TerrainError, match=EXPECTED[name]):
            read_heightmap(path)


def test_unreadable_inputs_on_the_cli_print_one_line(tmp_path: Path):
    paths = _garbage(tmp_path)
    for name in ("garbage.png", "garbage.hgt", "garbage.npy", "trunc_ok.tif", "folder.tif"):
        line = _fails("analyze", str(paths[name]), "--json")
        assert EXPECTED[name] in line
        assert "does not exist" not in line


def test_cell_size_must_be_positive_and_messages_show_plain_numbers(tmp_path: Path):
    np.save(tmp_path / "x.npy", np.zeros((8, 8), np.float32))
    for bad in ("-1", "0"):
        line = _fails("analyze", str(tmp_path / "x.npy"), "--cell-size", bad)
        assert f"--cell-size={bad} must be a finite length > 0 m" in line
    line = _fails("analyze", str(tmp_path / "x.npy"), "--resample", "0")
    assert "--resample=0 must be a finite length > 0 m" in line
    with pytest.raises(TerrainError, match=r"cell_size_m=0\.0 must be finite and > 0"):
        read_heightmap(tmp_path / "x.npy", cell_size_m=0.0)
    with pytest.raises(TerrainError) as info:
        Heightmap.from_array(np.zeros((4, 4)), 0.0)
    assert "got 0.0" in str(info.value) and "np." not in str(info.value)
    with pytest.raises(TerrainError) as info:
        Heightmap.from_array(np.zeros((4, 4)), (1.0, np.float64(-2.0)))
    assert "=-2.0 must be finite and > 0" in str(info.value) and "np." not in str(info.value)
    with pytest.raises(TerrainError) as info:
        Heightmap.from_array(np.zeros((4, 4))).resample(np.float64(0.0))
    assert "cell_size_m=0.0 must" in str(info.value) and "np." not in str(info.value)


def test_resample_keeps_the_extent_with_the_nearest_whole_number_of_cells(tmp_path: Path):
    rng = np.random.default_rng(1)
    np.save(tmp_path / "x.npy", rng.random((100, 100)).astype(np.float32))
    hm = read_heightmap(tmp_path / "x.npy", window=(10, 10, 64, 64))
    out = hm.resample(2.0)
    assert out.extent_m == pytest.approx(hm.extent_m)  # 63 m a side, as before
    assert out.shape == (33, 33)  # round(63 / 2) = 32 cells
    assert out.cell_size_m == pytest.approx((63 / 32, 63 / 32))
    assert hm.resample(0.5).cell_size_m == pytest.approx((0.5, 0.5))  # 126 whole cells: exact
    proc = _terrain(
        "analyze", str(tmp_path / "x.npy"), "--window", "10,10,64,64", "--resample", "2", "--json"
    )
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["shape"] == [33, 33]
    assert summary["cell_size_m"] == pytest.approx([1.96875, 1.96875])


def test_bad_preset_file_names_each_field_and_value(tmp_path: Path):
    bad = tmp_path / "bad.toml"
    bad.write_text("size = 100\ncell_size_m = -1.0\n[noise]\noctaves = 3\nwobble = 2\n")
    line = _fails("analyze", "--preset", str(bad))
    assert "preset bad.toml: cell_size_m=-1.0: Input should be greater than 0" in line
    assert "noise.wobble=2: Extra inputs are not permitted" in line


@pytest.mark.parametrize("kept_bytes", [300, 30_000], ids=["header", "pixels"])
def test_a_truncated_geotiff_names_the_real_cause_in_one_line(tmp_path: Path, kept_bytes: int):
    # A real DEM cut short, in its tags (header) or in its pixel strips (pixels).
    dem = Path(__file__).resolve().parents[2] / "terrain" / "jacksboro_fault_dem.tif"
    cut = tmp_path / "cut.tif"
    cut.write_bytes(dem.read_bytes()[:kept_bytes])
    line = _fails("analyze", str(cut))
    assert line.startswith("error: cut.tif: "), line
    assert f"the file is damaged or cut short ({kept_bytes} bytes)" in line, line
    assert "See previous exception" not in line and "south-up" not in line, line
    assert "IO error" in line or "TIFFReadEncodedStrip" in line, line  # GDAL's own words
