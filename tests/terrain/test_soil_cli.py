"""``terrain analyze --soil-*`` as a user runs it: real subprocesses, real GeoTIFFs."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import rasterio
from rasterio.transform import Affine

from mjtestbed.enums import TerrainClass


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "mjtestbed", "terrain", "analyze", *args],
        capture_output=True,
        text=True,
        timeout=120,
    )


def _tif(path, data, crs, px):
    with rasterio.open(
        path, "w", driver="GTiff", width=data.shape[1], height=data.shape[0], count=1,
        dtype=data.dtype, crs=crs, transform=Affine(px, 0, 500_000.0, 0, -px, 4_000_064.0),
    ) as dst:  # fmt: skip
        dst.write(data, 1)
    return path


def test_soil_climate_writes_the_layer_and_the_causes(tmp_path):
    out = tmp_path / "a"
    proc = run(
        "--preset", "small_test", "--seed", "3", "--soil-climate", "wet", "--soil-rain", "10,12",
        "--json", "--out", str(out),
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    s = json.loads(proc.stdout)
    soil = s["soil"]
    assert soil["source"] == "procedural" and soil["climate"] == "wet"
    assert soil["vehicle"]["vci1"] == pytest.approx(16.25, abs=0.01)
    causes = soil["no_go_by_cause"]
    assert set(causes) == {"nodata", "slope", "soil_strength", "soil_slope", "soil_margin"}
    assert sum(causes.values()) == pytest.approx(s["fractions"]["NO_GO"])
    assert causes["soil_strength"] > 0.0
    assert set(soil["gradeability_deg"]["types"]) == {"rock", "GW", "SP", "SM", "ML", "CL", "CH"}
    for name in (
        "soil_type.tif",
        "soil_rci.tif",
        "soil_wetness.tif",
        "no_go_cause.tif",
        "soil.png",
    ):
        assert str(out / name) in s["outputs"]
    with rasterio.open(out / "classes.tif") as c, rasterio.open(out / "no_go_cause.tif") as k:
        classes, cause = c.read(1), k.read(1)
    assert np.array_equal(classes == TerrainClass.NO_GO, cause > 0)
    assert json.loads((out / "summary.json").read_text())["soil"] == soil
    # the same seed gives the same soil
    again = run("--preset", "small_test", "--seed", "3", "--soil-climate", "wet", "--json")
    assert json.loads(again.stdout)["soil"]["type_fractions"] == soil["type_fractions"]


def test_paper_climate_is_todays_analysis():
    base = run("--preset", "small_test", "--seed", "3", "--json")
    paper = run("--preset", "small_test", "--seed", "3", "--soil-climate", "paper", "--json")
    assert base.returncode == paper.returncode == 0
    assert json.loads(paper.stdout) == json.loads(base.stdout)
    assert "soil" not in json.loads(base.stdout)


def test_a_soil_raster_in_another_crs_is_one_line_naming_both(tmp_path):
    dem = _tif(
        tmp_path / "dem.tif",
        np.random.default_rng(0).random((32, 32), np.float32),
        "EPSG:32633",
        2.0,
    )
    soil = _tif(tmp_path / "soil.tif", np.full((8, 8), 7, np.uint8), "EPSG:4326", 8.0)
    proc = run(str(dem), "--soil-file", str(soil))
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("error: soil raster soil.tif has CRS EPSG:4326")
    assert "dem.tif has CRS EPSG:32633" in lines[0]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--soil-climate", "paper", "--soil-rain", "1,1"], "paper means no soil layer"),
        (["--soil-rain", "-3,2"], "--soil-rain='-3,2'"),
        (["--soil-climate", "monsoon"], "soil climate='monsoon' is unknown"),
        (["--soil-texture", "a.tif,b.tif"], "three paths SAND,SILT,CLAY"),
    ],
)
def test_bad_soil_options(args, message):
    proc = run("--preset", "small_test", *args)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], proc.stderr
