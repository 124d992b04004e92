"""Areas of operations cut from DEMs written here: windowed reads equal full reads, CRS kept,
voids stay NO_GO, and every bad request is a one-line error."""

from __future__ import annotations

import math
import tracemalloc

import numpy as np
import pytest
import rasterio
from rasterio.transform import Affine

from mjtestbed.enums import TerrainClass
from mjtestbed.errors import SamplingError, TerrainError
from mjtestbed.kernel.config import parse_config
from mjtestbed.kernel.scenario import build_scenario
from mjtestbed.terrain.ao import inspect_area, read_area
from mjtestbed.terrain.geo import georeference_for
from mjtestbed.terrain.io import read_heightmap

UTM_WEST, UTM_NORTH = 500_000.0, 4_650_000.0  # EPSG:32633, a 30 m grid
LON0, LAT0, RES_DEG = 14.0, 42.0, 1.0 / 3600.0  # a 1-arc-second geographic grid


def _write(path, data, crs, transform, nodata=None):
    with rasterio.open(
        path, "w", driver="GTiff", width=data.shape[1], height=data.shape[0], count=1,
        dtype=data.dtype, crs=crs, transform=transform, nodata=nodata, tiled=True,
        blockxsize=256, blockysize=256, compress="deflate",
    ) as dst:  # fmt: skip
        dst.write(data, 1)


@pytest.fixture(scope="module")
def utm_tif(tmp_path_factory):
    rng = np.random.default_rng(7)
    rows, cols = 300, 400
    yy, xx = np.mgrid[0:rows, 0:cols]
    elev = 200 + 40 * np.sin(xx / 37.0) * np.cos(yy / 23.0) + rng.normal(0, 0.5, (rows, cols))
    path = tmp_path_factory.mktemp("ao") / "utm.tif"
    _write(path, elev.astype(np.float32), "EPSG:32633", Affine(30, 0, UTM_WEST, 0, -30, UTM_NORTH))
    return path


@pytest.fixture(scope="module")
def srtm_like_tif(tmp_path_factory):
    """A geographic int16 tile with SRTM voids (-32768) in one corner."""
    rows = cols = 600
    yy, xx = np.mgrid[0:rows, 0:cols]
    elev = (500 + 0.8 * xx + 30 * np.sin(yy / 40.0)).astype(np.int16)
    elev[:80, :120] = -32768
    path = tmp_path_factory.mktemp("ao") / "srtm.tif"
    t = Affine(RES_DEG, 0, LON0 - 0.5 * RES_DEG, 0, -RES_DEG, LAT0 + 0.5 * RES_DEG)
    _write(path, elev, "EPSG:4326", t, nodata=-32768)
    return path


def test_file_crs_bbox_and_window_equal_a_crop_of_the_full_read(utm_tif):
    full = read_heightmap(utm_tif)
    bbox = (UTM_WEST + 3000.0, UTM_NORTH - 6000.0, UTM_WEST + 9000.0, UTM_NORTH - 1500.0)
    ao = read_area(utm_tif, bbox=bbox, bbox_crs="file")
    info = inspect_area(utm_tif, bbox=bbox, bbox_crs="file")
    r0, c0, rows, cols = info.pixel_window
    # centres inside: x0 + 15 + 30 c >= W + 3000 -> c >= 99.5 -> 100; rows from 50 (N - 1500)
    assert (r0, c0) == (50, 100) and ao.shape == (rows, cols) == (150, 200)
    ref = full.window(r0, c0, rows, cols)
    np.testing.assert_array_equal(ao.elevation_m, ref.elevation_m)
    assert ao.origin_m == ref.origin_m and ao.transform == ref.transform and ao.crs == "EPSG:32633"
    win = read_area(utm_tif, bbox=bbox, bbox_crs="file", window=(10, 20, 40, 60))
    np.testing.assert_array_equal(win.elevation_m, full.window(60, 120, 40, 60).elevation_m)
    assert win.origin_m == full.window(60, 120, 40, 60).origin_m


def test_lonlat_bbox_on_a_utm_file_selects_the_same_ground(utm_tif):
    ao = read_area(utm_tif)
    geo = georeference_for(ao)
    lat_sw, lon_sw, _ = geo.world_to_geodetic(np.array([UTM_WEST + 3000.0, 4_642_000.0, 0.0]))
    lat_ne, lon_ne, _ = geo.world_to_geodetic(np.array([UTM_WEST + 6000.0, 4_646_000.0, 0.0]))
    cut = read_area(utm_tif, bbox=(float(lon_sw), float(lat_sw), float(lon_ne), float(lat_ne)))
    x0, y0, x1, y1 = cut.extent_m
    # the lon/lat box's projection covers the UTM box (its edges bow by < 2 pixels)
    assert x0 <= UTM_WEST + 3015 and x1 >= UTM_WEST + 5985 and y0 <= 4_642_015
    assert x1 - x0 < 3000 + 4 * 30 and y1 - y0 < 4000 + 4 * 30


def test_geographic_ao_keeps_voids_crs_and_geodetic_origin_after_a_resample(srtm_like_tif):
    lon_e, lat_s = LON0 + 300 * RES_DEG, LAT0 - 200 * RES_DEG
    bbox = (LON0 - 1e-9, lat_s, lon_e, LAT0 + 1e-9)
    ao = read_area(srtm_like_tif, bbox=bbox, resample_m=15.0)
    assert ao.crs == "EPSG:4326" and ao.transform is not None
    assert math.isclose(ao.cell_size_m[0], 15.0, rel_tol=0.05)
    # the void corner is nodata and NO_GO; the rest is not
    from mjtestbed.terrain.analysis import analyze

    classes = analyze(ao).classes
    r, c = ao.xy_to_rc(*ao.rc_to_xy(5, 5))
    assert ao.nodata[int(r), int(c)] and classes[int(r), int(c)] == TerrainClass.NO_GO
    assert not ao.nodata[-1, -1]
    # the south-west post is still at its own latitude and longitude
    lat, lon, _ = georeference_for(ao).world_to_geodetic(np.array([*ao.rc_to_xy(ao.shape[0] - 1, 0),
                                                                   0.0]))  # fmt: skip
    assert abs(float(lat) - (LAT0 - 200 * RES_DEG)) < 1e-7
    assert abs(float(lon) - LON0) < 1e-7


def test_a_small_ao_of_a_big_tile_is_read_windowed(tmp_path):
    rows = cols = 4096  # 64 MB as float32, 128 MB as the float64 a whole read would make
    ramp = np.broadcast_to(np.arange(cols, dtype=np.float32), (rows, cols))
    path = tmp_path / "big.tif"
    _write(
        path, np.ascontiguousarray(ramp), "EPSG:32633", Affine(30, 0, UTM_WEST, 0, -30, UTM_NORTH)
    )
    bbox = (UTM_WEST + 60_000, UTM_NORTH - 63_000, UTM_WEST + 63_000, UTM_NORTH - 60_000)
    tracemalloc.start()
    try:
        ao = read_area(path, bbox=bbox, bbox_crs="file")
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert ao.shape == (100, 100) and float(ao.elevation_m[0, 0]) == 2000.0
    assert peak < 8e6, f"reading a 100 x 100 AO allocated {peak / 1e6:.1f} MB"


def test_bad_ao_requests_are_one_line_errors(utm_tif, srtm_like_tif, tmp_path):
    with pytest.raises(TerrainError, match=r"terrain.bbox .* lies outside utm.tif, whose bounds"):
        read_area(utm_tif, bbox=(0.0, 0.0, 1000.0, 1000.0), bbox_crs="file")
    with pytest.raises(TerrainError, match=r"extends beyond utm.tif"):
        read_area(utm_tif, bbox=(UTM_WEST - 900, UTM_NORTH - 900, UTM_WEST + 900, UTM_NORTH),
                  bbox_crs="file")  # fmt: skip
    with pytest.raises(TerrainError, match=r"lon/lat = .* in the file's CRS lies outside"):
        read_area(srtm_like_tif, bbox=(20.0, 10.0, 20.1, 10.1))
    with pytest.raises(TerrainError, match=r"terrain.window .* must lie inside the 300 x 400"):
        read_area(utm_tif, window=(290, 0, 20, 20))
    with pytest.raises(TerrainError, match=r"about [\d,]+ MB .* over terrain.max_memory_mb=100; a "
                       r"terrain.resample_m of at least [\d.]+ m fits"):  # fmt: skip
        read_area(utm_tif, resample_m=0.4, max_memory_mb=100)
    with pytest.raises(
        TerrainError, match=r"m.npy is not georeferenced .* with terrain.bbox_crs='file'"
    ):
        np.save(tmp_path / "m.npy", np.zeros((20, 20), np.float32))
        read_area(tmp_path / "m.npy", bbox=(1.0, 1.0, 5.0, 5.0))


def test_episode_config_errors_name_the_terrain_fields(utm_tif):
    from mjtestbed.errors import ConfigError

    with pytest.raises(ConfigError, match=r"terrain.bbox cut an AO from terrain.file"):
        parse_config({"terrain": {"preset": "rolling", "bbox": [0, 0, 1, 1]}})
    with pytest.raises(ConfigError, match=r"W < E, S < N"):
        parse_config({"terrain": {"file": str(utm_tif), "bbox": [1, 0, 0, 1]}})
    cfg = parse_config({
        "backend": "kinematic",
        "terrain": {"file": str(utm_tif), "bbox": [UTM_WEST + 3000, UTM_NORTH - 4000,
                                                   UTM_WEST + 4500, UTM_NORTH - 2500],
                    "bbox_crs": "file"},
        "mission": {"min_distance_m": 5000.0},
    })  # fmt: skip
    with pytest.raises(SamplingError, match=r"no traversable component large enough .* its "
                       r"largest spans \d+ m across"):  # fmt: skip
        build_scenario(cfg, 0)
