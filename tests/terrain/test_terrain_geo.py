"""Georeference: known ECEF points, millimetre round trips, DEM CRSs, the [terrain.geo] config."""

from __future__ import annotations

import math

import numpy as np
import pytest
import rasterio
from rasterio.transform import Affine

from mjtestbed.errors import ConfigError
from mjtestbed.kernel.config import load_config
from mjtestbed.terrain.geo import (
    DEFAULT_ORIGIN,
    WGS84_A_M,
    WGS84_F,
    GeoConfig,
    GeoReference,
    georeference_for,
)
from mjtestbed.terrain.heightmap import Heightmap
from mjtestbed.terrain.io import read_heightmap

E2 = WGS84_F * (2.0 - WGS84_F)


def ecef_of(lat_deg: float, lon_deg: float, h_m: float) -> np.ndarray:
    """The textbook geodetic -> ECEF formula (independent of pyproj)."""
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    n = WGS84_A_M / math.sqrt(1.0 - E2 * math.sin(lat) ** 2)
    return np.array(
        [
            (n + h_m) * math.cos(lat) * math.cos(lon),
            (n + h_m) * math.cos(lat) * math.sin(lon),
            (n * (1.0 - E2) + h_m) * math.sin(lat),
        ]
    )


def test_origin_on_the_equator_is_on_the_x_axis_and_axes_point_east_north_up():
    geo = GeoReference.at(0.0, 0.0, 0.0)
    np.testing.assert_allclose(geo.world_to_ecef(np.zeros(3)), [WGS84_A_M, 0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(
        geo.world_to_ecef(np.array([0.0, 0.0, 100.0])), [WGS84_A_M + 100.0, 0.0, 0.0], atol=1e-6
    )
    # 1 km east along the equator: longitude 1000 / a (to ~25 µm at this distance)
    lam = 1000.0 / WGS84_A_M
    np.testing.assert_allclose(
        geo.world_to_ecef(np.array([1000.0, 0.0, 0.0])),
        [WGS84_A_M * math.cos(lam), WGS84_A_M * math.sin(lam), 0.0],
        atol=1e-3,
    )
    # 1 km north along the central meridian (true scale): latitude 1000 / (a (1 - e²))
    phi = math.degrees(1000.0 / (WGS84_A_M * (1.0 - E2)))
    np.testing.assert_allclose(
        geo.world_to_ecef(np.array([0.0, 1000.0, 0.0])), ecef_of(phi, 0.0, 0.0), atol=1e-3
    )
    # the frame at the origin: x east = +Y, y north = +Z, z up = +X
    np.testing.assert_allclose(
        geo.rotation_to_ecef(np.zeros(3)), [[0, 0, 1], [1, 0, 0], [0, 1, 0]], atol=1e-9
    )


def test_origin_at_45_north_matches_the_textbook_formula():
    geo = GeoReference.at(45.0, 10.0, 250.0)
    origin = geo.world_to_ecef(np.zeros(3))
    np.testing.assert_allclose(origin, ecef_of(45.0, 10.0, 250.0), atol=1e-6)
    lat, lon, h = geo.world_to_geodetic(np.array([0.0, 0.0, 30.0]))
    assert (float(lat), float(lon), float(h)) == pytest.approx((45.0, 10.0, 280.0), abs=1e-12)
    up = geo.world_to_ecef(np.array([0.0, 0.0, 100.0])) - geo.world_to_ecef(np.zeros(3))
    phi, lam = math.radians(45.0), math.radians(10.0)
    normal = [math.cos(phi) * math.cos(lam), math.cos(phi) * math.sin(lam), math.sin(phi)]
    np.testing.assert_allclose(up, 100.0 * np.array(normal), atol=1e-6)
    east = geo.rotation_to_ecef(np.zeros(3))[:, 0]
    np.testing.assert_allclose(east, [-math.sin(lam), math.cos(lam), 0.0], atol=1e-9)


@pytest.mark.parametrize("origin", [(0.0, 0.0, 0.0), (45.0, 7.5, 300.0), (-33.9, 151.2, -20.0)])
def test_round_trips_hold_to_a_millimetre(origin):
    geo = GeoReference.at(*origin)
    rng = np.random.default_rng(17)
    p = np.column_stack(
        [rng.uniform(-20e3, 20e3, 500), rng.uniform(-20e3, 20e3, 500), rng.uniform(-100, 3e3, 500)]
    )
    assert np.abs(geo.ecef_to_world(geo.world_to_ecef(p)) - p).max() < 1e-3
    assert np.abs(geo.geodetic_to_world(*geo.world_to_geodetic(p)) - p).max() < 1e-3
    e = geo.world_to_ecef(p)
    assert np.abs(geo.geodetic_to_ecef(*geo.ecef_to_geodetic(e)) - e).max() < 1e-3
    v = rng.normal(size=(500, 3)) * 10.0
    back = geo.ecef_vector_to_world(p, geo.world_vector_to_ecef(p, v))
    assert np.abs(back - v).max() < 1e-6


def test_projected_dem_keeps_its_crs(tmp_path):
    # UTM 32N: easting 500 000 is the central meridian, 9° E
    path = tmp_path / "utm.tif"
    elev = np.full((8, 8), 400.0, np.float32)
    with rasterio.open(
        path, "w", driver="GTiff", height=8, width=8, count=1, dtype="float32",
        crs="EPSG:32632", transform=Affine(10.0, 0.0, 499_980.0, 0.0, -10.0, 5_000_040.0),
    ) as dst:  # fmt: skip
        dst.write(elev, 1)
    hm = read_heightmap(path)
    geo = georeference_for(hm, GeoConfig(origin_alt_m=47.0))
    assert geo.source == "dem"
    lat, lon, h = geo.world_to_geodetic(np.array([500_000.0, 5_000_000.0, 400.0]))
    assert float(lon) == pytest.approx(9.0, abs=1e-9)
    assert 45.0 < float(lat) < 45.2
    assert float(h) == pytest.approx(447.0)
    with pytest.raises(ConfigError, match="origin_lat_deg"):
        georeference_for(hm, GeoConfig(origin_lat_deg=1.0, origin_lon_deg=2.0))


def test_geographic_dem_posts_land_on_their_own_latitude_and_longitude(tmp_path):
    path = tmp_path / "geo.tif"
    rows, cols = 40, 30
    west, north, px = 7.0, 46.0, 1.0 / 1200.0  # 3 arc-second posts
    with rasterio.open(
        path, "w", driver="GTiff", height=rows, width=cols, count=1, dtype="float32",
        crs="EPSG:4326", transform=Affine(px, 0.0, west, 0.0, -px, north),
    ) as dst:  # fmt: skip
        dst.write(np.zeros((rows, cols), np.float32), 1)
    hm = read_heightmap(path)
    geo = georeference_for(hm)
    r, c = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    x = hm.origin_m[0] + c * float(np.mean(hm.dx_m))
    y = hm.origin_m[1] + (rows - 1 - r) * hm.dy_m
    lat, lon, _ = geo.world_to_geodetic(np.stack([x, y, np.zeros_like(x)], axis=-1))
    np.testing.assert_allclose(lat, north - (r + 0.5) * px, atol=1e-9)
    np.testing.assert_allclose(lon, west + (c + 0.5) * px, atol=1e-9)


def test_config_section_sets_the_origin_and_refuses_half_an_origin(tmp_path):
    toml = tmp_path / "run.toml"
    toml.write_text(
        '[terrain]\npreset = "small_test"\n\n[terrain.geo]\n'
        "origin_lat_deg = 48.5\norigin_lon_deg = -123.25\norigin_alt_m = 12.0\n"
    )
    cfg = load_config(toml)
    hm = Heightmap.from_array(np.zeros((4, 4)), 1.0)
    geo = georeference_for(hm, cfg.terrain.geo)
    assert (geo.origin_lat_deg, geo.origin_lon_deg, geo.alt_m) == pytest.approx((48.5, -123.25, 12))
    assert geo.source == "config"
    default = georeference_for(hm, load_config(None).terrain.geo)
    assert (default.origin_lat_deg, default.origin_lon_deg, default.alt_m) == DEFAULT_ORIGIN
    assert default.source == "default"
    toml.write_text('[terrain]\npreset = "small_test"\n\n[terrain.geo]\norigin_lat_deg = 95.0\n')
    with pytest.raises(ConfigError, match=r"terrain\.geo\.origin_lat_deg"):
        load_config(toml)
    toml.write_text('[terrain]\npreset = "small_test"\n\n[terrain.geo]\norigin_lon_deg = 5.0\n')
    with pytest.raises(ConfigError, match="origin_lat_deg and origin_lon_deg go together"):
        load_config(toml)
