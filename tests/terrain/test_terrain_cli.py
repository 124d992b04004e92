"""``mjtestbed terrain`` as a user runs it: real subprocesses, real files."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import rasterio
from PIL import Image

from mjtestbed.cli.terrain import CLASS_COLOURS_RGB, map_scale, scale_bar_m
from mjtestbed.enums import TerrainClass
from mjtestbed.terrain.io import read_heightmap

ROOT = Path(__file__).resolve().parents[2]


def run(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    proc = subprocess.run(
        [sys.executable, "-m", "mjtestbed", "terrain", *args],
        capture_output=True,
        text=True,
        timeout=120,
    )
    if check and proc.returncode != 0:
        pytest.fail(f"exit {proc.returncode}\nstdout:\n{proc.stdout}\nstderr:\n{proc.stderr}")
    return proc


def test_analyze_json_and_out_dir(tmp_path):
    out = tmp_path / "terrain"
    proc = run("analyze", "--preset", "small_test", "--seed", "3", "--json", "--out", str(out))
    s = json.loads(proc.stdout)
    assert s["shape"] == [128, 128] and s["cell_size_m"] == [1.0, 1.0]
    assert s["nodata_fraction"] == 0.0
    assert set(s["fractions"]) == {"NO_GO", "KEY_TERRAIN", "MOBILITY_CORRIDOR"}
    assert sum(s["fractions"].values()) == pytest.approx(1.0)
    assert set(s["slope_deg"]) >= {"mean", "p50", "p95", "max"}
    assert s["elevation_m"]["min"] < s["elevation_m"]["max"]
    with rasterio.open(out / "classes.tif") as src:
        classes = src.read(1)
    with rasterio.open(out / "slope_deg.tif") as src:
        slope = src.read(1)
    assert classes.shape == slope.shape == (128, 128)
    assert (classes == TerrainClass.NO_GO).mean() == pytest.approx(s["fractions"]["NO_GO"])
    assert np.all((slope > 30.0) == (classes == TerrainClass.NO_GO))
    with Image.open(out / "classes.png") as img:
        rgb = np.asarray(img.convert("RGB"))
    k = map_scale(classes.shape)  # the 128-cell map is drawn 4 px a cell
    assert k == 4 and rgb.shape[1] == 128 * k and rgb.shape[0] > 128 * k
    cells = rgb[: 128 * k, : 128 * k][::k, ::k]
    for tc in TerrainClass:
        assert np.all(cells[classes == tc] == CLASS_COLOURS_RGB[tc.name])
    legend = rgb[128 * k :]  # below the map: a swatch of each class, then the scale bar
    for tc in TerrainClass:
        assert np.all(legend == CLASS_COLOURS_RGB[tc.name], axis=-1).sum() >= 100, tc.name
    assert scale_bar_m(128.0) == 20.0  # a quarter of the map's 128 m, rounded down to 1-2-5
    bar = np.all(legend == 0, axis=-1).sum(axis=1).max()  # the longest black run of a row
    assert bar >= 20 * k, bar  # 20 m of 1 m cells at 4 px a cell (and the text beside it)
    assert json.loads((out / "summary.json").read_text())["shape"] == [128, 128]


def test_generate_then_analyze_and_sample_the_file(tmp_path):
    png = tmp_path / "map.png"
    run("generate", "--preset", "small_test", "--seed", "4", "--size", "96", "--out", str(png))
    assert png.is_file() and (tmp_path / "map.png.json").is_file()
    hm = read_heightmap(png)
    assert hm.shape == (96, 96)
    from_file = json.loads(run("analyze", str(png), "--method", "horn", "--json").stdout)
    from_preset = json.loads(
        run("analyze", "--preset", "small_test", "--seed", "4", "--size", "96", "--method",
            "horn", "--json").stdout
    )  # fmt: skip
    # a 16-bit PNG quantises elevation to ~1.5 mm: the classes barely move
    for name, frac in from_preset["fractions"].items():
        assert from_file["fractions"][name] == pytest.approx(frac, abs=0.01)
    tif = tmp_path / "map.tif"
    run("generate", "--preset", "small_test", "--seed", "4", "--size", "96", "--out", str(tif))
    proc = run("sample", str(tif), "--n", "200", "--classes", "KEY_TERRAIN", "--clearance-m",
               "1.5", "--seed", "9", "--json")  # fmt: skip
    out = json.loads(proc.stdout)
    assert out["n"] == 200 and len(out["points"]) == 200
    from mjtestbed.terrain.analysis import analyze

    a = analyze(read_heightmap(tif))
    for p in out["points"]:
        assert p["cls"] == "KEY_TERRAIN"
        assert a.classes[p["row"], p["col"]] == TerrainClass.KEY_TERRAIN
        r, c = hm.xy_to_rc(p["x_m"], p["y_m"])
        assert (round(float(r)), round(float(c))) == (p["row"], p["col"])


def _err(proc: subprocess.CompletedProcess) -> str:
    # rich may wrap the one-line message at the console width: compare with spaces normalised
    assert "Traceback" not in proc.stderr
    return " ".join(proc.stderr.split())


def test_user_errors_are_clear_and_exit_2(tmp_path):
    proc = run("analyze", str(tmp_path / "missing.tif"), "--json", check=False)
    assert proc.returncode == 2 and "does not exist" in _err(proc)
    proc = run("sample", "--preset", "small_test", "--n", "5", "--classes", "KEY_TERRAIN",
               "--clearance-m", "500", check=False)  # fmt: skip
    assert proc.returncode == 2
    msg = _err(proc)
    assert "no admissible cell" in msg and "KEY_TERRAIN" in msg and "clearance_m=500" in msg
    proc = run("analyze", "--preset", "no_such_preset", check=False)
    assert proc.returncode == 2 and "unknown" in _err(proc)


def test_analyze_and_sample_a_real_srtm_tile_with_bbox(tmp_path):
    n = 1201
    y, x = np.mgrid[0:n, 0:n]
    tile = (800 + 40 * np.sin(x / 15.0) + 30 * np.cos(y / 11.0)).astype(">i2")
    tile[500:510, 500:520] = -32768  # a void
    hgt = tmp_path / "N45E006.hgt"
    tile.tofile(hgt)
    s = json.loads(run("analyze", str(hgt), "--bbox", "6.4,45.55,6.5,45.6", "--json").stdout)
    assert s["shape"] == [61, 121]
    dx, dy = s["cell_size_m"]
    assert dy == pytest.approx(92.66, abs=0.01) and dx == pytest.approx(64.9, abs=0.2)
    s = json.loads(run("analyze", str(hgt), "--window", "480,480,60,60", "--json").stdout)
    assert s["nodata_fraction"] == pytest.approx(200 / 3600)
    assert s["fractions"]["NO_GO"] >= s["nodata_fraction"]
    out = json.loads(
        run("sample", str(hgt), "--window", "480,480,60,60", "--n", "50", "--json").stdout
    )
    rows_cols = {(p["row"], p["col"]) for p in out["points"]}
    assert not any(500 - 480 <= r < 510 - 480 and 500 - 480 <= c < 520 - 480 for r, c in rows_cols)


def test_bbox_is_lon_lat_by_default_as_on_episode_run(tmp_path):
    from mjtestbed.terrain.ao import inspect_area

    dem = ROOT / "terrain" / "jacksboro_fault_dem.tif"
    bbox = "-84.228,36.5775,-84.172,36.6225"  # the real-scale supply run's AO
    s = json.loads(run("analyze", str(dem), f"--bbox={bbox}", "--json").stdout)
    area = inspect_area(dem, bbox=tuple(float(v) for v in bbox.split(",")), bbox_crs="lonlat")
    assert tuple(s["shape"]) == tuple(area.grid_shape)  # the AO an episode drives
    same = json.loads(run("analyze", str(dem), f"--bbox={bbox}", "--bbox-crs", "file",
                          "--json").stdout)  # fmt: skip
    assert same["shape"] == s["shape"]  # this file's CRS is lon/lat itself
    # a preset has no CRS: a lon/lat bbox cannot be placed on it, the map's metres can
    bad = run("analyze", "--preset", "small_test", "--bbox", "0,0,50,50", check=False)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    assert bad.stderr.strip().endswith("with --bbox-crs file"), bad.stderr
    ok = run("analyze", "--preset", "small_test", "--bbox", "0,0,50,50", "--bbox-crs", "file",
             "--json")  # fmt: skip
    assert json.loads(ok.stdout)["shape"] == [51, 51]
