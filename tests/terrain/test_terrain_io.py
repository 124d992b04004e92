"""Heightmap I/O with real files: PNG, npy, GeoTIFF, geographic grids, SRTM .hgt, DTED."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import rasterio
from PIL import Image
from rasterio.transform import Affine

from mjtestbed.enums import TerrainClass
from mjtestbed.errors import TerrainError
from mjtestbed.terrain.analysis import analyze
from mjtestbed.terrain.heightmap import EARTH_RADIUS_M, Heightmap
from mjtestbed.terrain.io import parse_bbox, read_heightmap, sidecar_path, write_heightmap
from mjtestbed.terrain.presets import generate_preset


def from_origin(west: float, north: float, xres: float, yres: float) -> Affine:
    """North-up transform (rasterio's own ``from_origin`` uses affine's deprecated ``*``)."""
    return Affine(xres, 0.0, west, 0.0, -yres, north)


@pytest.fixture(scope="module")
def small():
    return generate_preset("small_test", seed=2)


@pytest.mark.parametrize("bits", [8, 16])
def test_png_round_trip_through_sidecar(tmp_path, small, bits):
    path = write_heightmap(small, tmp_path / "map.png", bit_depth=bits)
    meta = json.loads(sidecar_path(path).read_text())
    z_min, z_max = small.valid_range_m
    assert meta["z_range_m"] == [z_min, z_max] and meta["bit_depth"] == bits
    with Image.open(path) as img:
        arr = np.asarray(img)
    assert arr.dtype == (np.uint8 if bits == 8 else np.uint16)
    assert arr.min() == 0 and arr.max() == 2**bits - 1  # intensity spans the full range
    back = read_heightmap(path)
    step = (z_max - z_min) / (2**bits - 1)
    assert back.shape == small.shape and back.cell_size_m == small.cell_size_m
    assert back.origin_m == small.origin_m
    assert np.abs(back.elevation_m - small.elevation_m).max() <= 0.5 * step + 1e-4


def test_png_intensity_is_linear_in_user_z_range(tmp_path):
    arr = np.array([[0, 65535], [32768, 13107]], np.uint16)
    Image.fromarray(arr).save(tmp_path / "raw.png")
    hm = read_heightmap(tmp_path / "raw.png", z_range=(100.0, 200.0), cell_size_m=2.0)
    expect = 100.0 + arr / 65535.0 * 100.0
    np.testing.assert_allclose(hm.elevation_m, expect, atol=1e-4)
    assert hm.cell_size_m == (2.0, 2.0)
    Image.fromarray(np.array([[0, 255], [51, 102]], np.uint8)).save(tmp_path / "raw8.png")
    hm8 = read_heightmap(tmp_path / "raw8.png", z_range=(0.0, 10.0))
    np.testing.assert_allclose(hm8.elevation_m, [[0.0, 10.0], [2.0, 4.0]], atol=1e-5)
    with pytest.raises(TerrainError, match="give z_range"):
        read_heightmap(tmp_path / "raw.png")


def test_nodata_round_trips_in_png_npy_and_geotiff(tmp_path, small):
    nodata = np.zeros(small.shape, bool)
    nodata[3:9, 40:50] = True
    hm = Heightmap(small.elevation_m, 2.0, 2.0, (100.0, -50.0), nodata)
    for name in ("m.png", "m.npy", "m.tif"):
        back = read_heightmap(write_heightmap(hm, tmp_path / name))
        assert np.array_equal(back.nodata, nodata), name
        assert back.origin_m == pytest.approx(hm.origin_m) and back.cell_size_m == (2.0, 2.0)
        err = np.abs(back.elevation_m - hm.elevation_m)[~nodata].max()
        assert err < 0.01, name
        assert np.all(analyze(back).classes[nodata] == TerrainClass.NO_GO)


def test_npy_without_sidecar_and_geotiff_exact(tmp_path, small):
    np.save(tmp_path / "plain.npy", small.elevation_m)
    hm = read_heightmap(tmp_path / "plain.npy", cell_size_m=0.5)
    assert hm.cell_size_m == (0.5, 0.5)
    assert np.array_equal(hm.elevation_m, small.elevation_m)
    back = read_heightmap(write_heightmap(small, tmp_path / "g.tif"))
    assert np.array_equal(back.elevation_m, small.elevation_m)  # float32 GeoTIFF is lossless
    assert back.extent_m == pytest.approx(small.extent_m)


def test_bbox_and_window_crop_and_resample(tmp_path, small):
    path = write_heightmap(small, tmp_path / "g.tif")
    crop = read_heightmap(path, bbox=(10.0, 20.0, 40.0, 60.0))
    assert crop.extent_m == pytest.approx((10.0, 20.0, 40.0, 60.0))
    assert crop.shape == (41, 31)
    # world positions are kept: the crop's elevation at a point equals the full map's
    assert crop.elevation_at(25.3, 33.7) == pytest.approx(small.elevation_at(25.3, 33.7))
    win = read_heightmap(path, window=(5, 7, 20, 30))
    assert np.array_equal(win.elevation_m, small.elevation_m[5:25, 7:37])
    res = read_heightmap(path, window=(0, 0, 11, 11), resample_m=0.25)
    assert res.shape == (41, 41) and res.cell_size_m == pytest.approx((0.25, 0.25))
    with pytest.raises(TerrainError, match="fewer than 2 x 2"):
        read_heightmap(path, bbox=(500.0, 500.0, 600.0, 600.0))
    assert parse_bbox("1,2,3,4") == (1.0, 2.0, 3.0, 4.0)
    with pytest.raises(TerrainError, match="W < E"):
        parse_bbox("3,2,1,4")


def _write_latlon(path, data, west, north, res):
    with rasterio.open(
        path, "w", driver="GTiff", width=data.shape[1], height=data.shape[0], count=1,
        dtype="float32", crs="EPSG:4326", transform=from_origin(west, north, res, res),
        nodata=-9999.0,
    ) as dst:  # fmt: skip
        dst.write(data.astype(np.float32), 1)


def test_geographic_grid_gets_metric_spacing_per_row(tmp_path):
    rows, cols, res = 120, 90, 1.0 / 1200.0  # 3 arc-second posts
    north = 60.1
    lat = north - (np.arange(rows) + 0.5) * res
    dx = np.radians(res) * EARTH_RADIUS_M * np.cos(np.radians(lat))
    dy = np.radians(res) * EARTH_RADIUS_M
    # A plane rising east at 20° in metres: z = tan(20°) * c * dx(row). Rows differ in z
    # (meridians converge), so compare the east-west slope against a huge-dy copy below.
    k = math.tan(math.radians(20.0))
    z_ew = k * np.arange(cols)[None, :] * dx[:, None]
    z_ns = np.repeat((k * (rows - 1 - np.arange(rows)) * dy)[:, None], cols, axis=1)
    z_ns[50, 40] = -9999.0  # a void
    _write_latlon(tmp_path / "ew.tif", z_ew, 10.0, north, res)
    _write_latlon(tmp_path / "ns.tif", z_ns, 10.0, north, res)
    ew = read_heightmap(tmp_path / "ew.tif")
    ns = read_heightmap(tmp_path / "ns.tif")
    assert ns.crs == "EPSG:4326"
    np.testing.assert_allclose(ew.dx_m, dx, rtol=1e-9)
    assert ns.dy_m == pytest.approx(dy, rel=1e-12)
    assert ew.dx_m[0] < ew.dx_m[-1]  # north rows are narrower
    assert ns.nodata.sum() == 1 and ns.nodata[50, 40]
    # north-south plane: 20° everywhere (the void is NO_GO, its fill creates no cliff)
    a = analyze(ns)
    valid = ~ns.nodata
    np.testing.assert_allclose(a.slope_deg[valid], 20.0, atol=0.05)
    assert a.classes[50, 40] == TerrainClass.NO_GO
    # east-west plane: with the per-row dx the x-gradient is exactly k in every row
    ew_flat = Heightmap(ew.elevation_m, ew.dx_m, 1e9)
    np.testing.assert_allclose(analyze(ew_flat).slope_deg, 20.0, atol=0.05)
    # a bbox in degrees
    crop = read_heightmap(tmp_path / "ns.tif", bbox=(10.01, 60.07, 10.05, 60.09))
    assert crop.shape == (24, 48)


def test_srtm_hgt_tile_with_voids(tmp_path):
    n = 1201  # SRTM3: 1° tile of 3 arc-second posts, big-endian int16, voids -32768
    y, x = np.mgrid[0:n, 0:n]
    tile = (500 + (x % 100) + 2 * (y % 50)).astype(">i2")
    tile[100:105, 200:210] = -32768
    path = tmp_path / "N45E006.hgt"
    tile.tofile(path)
    hm = read_heightmap(path)
    assert hm.shape == (n, n) and hm.crs == "EPSG:4326"
    assert hm.nodata.sum() == 50 and hm.nodata[100:105, 200:210].all()
    assert hm.dy_m == pytest.approx(math.radians(1 / 1200) * EARTH_RADIUS_M, rel=1e-9)
    lat0 = 46.0  # the first row of N45 is the 46° N edge (posts lie on integer degrees)
    assert hm.dx_m[0] == pytest.approx(hm.dy_m * math.cos(math.radians(lat0)), rel=1e-4)
    assert hm.valid_range_m == (500.0, 500.0 + 99 + 98)
    crop = read_heightmap(path, bbox=(6.5, 45.5, 6.6, 45.6))
    assert crop.shape == (121, 121)


def test_geographic_map_round_trips_through_png_and_npy(tmp_path):
    n = 1201
    tile = (1000 + np.add.outer(np.arange(n) % 37, np.arange(n) % 23)).astype(">i2")
    tile.tofile(tmp_path / "S10W070.hgt")
    hm = read_heightmap(tmp_path / "S10W070.hgt", window=(0, 0, 200, 300))
    assert hm.dx_m[0] > hm.dx_m[-1]  # rows run south from 9° S, away from the equator
    for name in ("geo.png", "geo.npy"):
        back = read_heightmap(write_heightmap(hm, tmp_path / name))
        np.testing.assert_allclose(back.dx_m, hm.dx_m, rtol=1e-12)  # per-row spacing kept
        assert back.dy_m == hm.dy_m and back.crs == "EPSG:4326"
        assert np.abs(back.elevation_m - hm.elevation_m).max() < 0.01


def test_dted_written_with_rasterio(tmp_path):
    n = 121  # DTED level 0: 30 arc-second posts, 121 x 121 for latitudes below 50°
    res = 1.0 / (n - 1)
    data = (100 + np.add.outer(np.arange(n), 2 * np.arange(n))).astype(np.int16)
    data[60, 60] = -32767  # DTED's void value
    path = tmp_path / "n45_e006.dt0"
    with rasterio.open(
        path, "w", driver="DTED", width=n, height=n, count=1, dtype="int16", crs="EPSG:4326",
        transform=from_origin(6.0 - res / 2, 46.0 + res / 2, res, res),
    ) as dst:  # fmt: skip
        dst.write(data, 1)
    hm = read_heightmap(path)
    assert hm.shape == (n, n) and hm.crs == "EPSG:4326"
    assert hm.nodata.sum() == 1 and hm.nodata[60, 60]
    valid = ~hm.nodata
    np.testing.assert_array_equal(hm.elevation_m[valid], data[valid].astype(np.float32))
    assert hm.dy_m == pytest.approx(math.radians(res) * EARTH_RADIUS_M, rel=1e-6)


def test_bad_files_give_clear_errors(tmp_path):
    with pytest.raises(TerrainError, match="does not exist"):
        read_heightmap(tmp_path / "missing.tif")
    Image.new("RGB", (4, 4)).save(tmp_path / "rgb.png")
    with pytest.raises(TerrainError, match="grayscale"):
        read_heightmap(tmp_path / "rgb.png", z_range=(0, 1))
    (tmp_path / "junk.tif").write_bytes(b"not a tiff")
    with pytest.raises(TerrainError, match="cannot read"):
        read_heightmap(tmp_path / "junk.tif")
    with pytest.raises(TerrainError, match=r"suffix '\.xyz'"):
        write_heightmap(generate_preset("small_test", size=8), tmp_path / "m.xyz")
