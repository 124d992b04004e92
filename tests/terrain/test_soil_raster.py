"""Soil rasters a user brings: real GeoTIFFs, aligned with the DEM, checked for CRS and extent."""

from __future__ import annotations

import numpy as np
import pytest
import rasterio
from rasterio.transform import Affine

from mjtestbed.errors import ConfigError, TerrainError
from mjtestbed.terrain.analysis import analyze
from mjtestbed.terrain.heightmap import Heightmap
from mjtestbed.terrain.io import read_heightmap, write_heightmap
from mjtestbed.terrain.soil import (
    analyze_soil,
    build_soil,
    load_soil_table,
    texture_to_uscs,
)
from mjtestbed.terrain.soil.raster import write_soil_outputs

TABLE = load_soil_table()


def from_origin(west: float, north: float, xres: float, yres: float) -> Affine:
    """North-up transform (rasterio's own ``from_origin`` uses affine's deprecated ``*``)."""
    return Affine(xres, 0.0, west, 0.0, -yres, north)


X0, Y0 = 500_000.0, 4_000_128.0  # UTM 33N, north-west corner of the DEM


def _dem(tmp_path, crs="EPSG:32633"):
    z = np.random.default_rng(0).random((64, 64)).astype(np.float32) * 3.0
    path = tmp_path / "dem.tif"
    with rasterio.open(
        path, "w", driver="GTiff", width=64, height=64, count=1, dtype="float32",
        crs=crs, transform=from_origin(X0, Y0, 2.0, 2.0),
    ) as dst:  # fmt: skip
        dst.write(z, 1)
    return read_heightmap(path)


def _raster(path, data, crs="EPSG:32633", x0=X0, y0=Y0, px=8.0, nodata=None):
    with rasterio.open(
        path, "w", driver="GTiff", width=data.shape[1], height=data.shape[0], count=1,
        dtype=data.dtype, crs=crs, transform=from_origin(x0, y0, px, px), nodata=nodata,
    ) as dst:  # fmt: skip
        dst.write(data, 1)
    return path


def _halves(left, right, dtype=np.uint8, n=16):
    data = np.full((n, n), left, dtype)
    data[:, n // 2 :] = right
    return data


def test_class_raster_is_resampled_to_the_dem_grid(tmp_path):
    hm = _dem(tmp_path)
    ch, sp = TABLE.code_of("CH"), TABLE.code_of("SP")
    src = _raster(tmp_path / "soil.tif", _halves(ch, sp))  # 16 x 16 pixels of 8 m = 128 m
    layer = build_soil(hm, "wet", soil_file=src)
    assert layer.type_code.shape == hm.shape
    assert (layer.type_code[:, :32] == ch).all() and (layer.type_code[:, 32:] == sp).all()
    assert layer.source == "classes:soil.tif"
    # written back with the DEM's georeferencing
    out = write_soil_outputs(analyze_soil(analyze(hm), layer), tmp_path / "out")
    with rasterio.open(tmp_path / "out" / "soil_type.tif") as r:
        assert r.crs.to_epsg() == 32633 and r.transform == from_origin(X0, Y0, 2.0, 2.0)
        assert np.array_equal(r.read(1), layer.type_code)
    assert (tmp_path / "out" / "soil.png") in out


def test_lookup_maps_survey_codes(tmp_path):
    hm = _dem(tmp_path)
    src = _raster(tmp_path / "survey.tif", _halves(310, 42, np.int16))
    lut = tmp_path / "lut.toml"
    lut.write_text('[codes]\n310 = "CL"\n42 = "GW"\n')
    layer = build_soil(hm, "arid", soil_file=src, lookup=lut)
    assert (layer.type_code[:, :32] == TABLE.code_of("CL")).all()
    assert (layer.type_code[:, 32:] == TABLE.code_of("GW")).all()
    lut.write_text('[codes]\n310 = "CL"\n')
    with pytest.raises(TerrainError, match=r"values \[42\] are not in the lookup"):
        build_soil(hm, "arid", soil_file=src, lookup=lut)
    lut.write_text('[codes]\n310 = "peat"\n42 = "GW"\n')
    with pytest.raises(ConfigError, match=r"codes\.310=.peat. is not a soil type"):
        build_soil(hm, "arid", soil_file=src, lookup=lut)


def test_a_different_crs_names_both(tmp_path):
    hm = _dem(tmp_path)
    src = _raster(tmp_path / "soil_utm34.tif", _halves(7, 3), crs="EPSG:32634")
    with pytest.raises(TerrainError) as err:
        build_soil(hm, "wet", soil_file=src, dem_name="dem.tif")
    msg = str(err.value)
    assert "soil_utm34.tif" in msg and "EPSG:32634" in msg
    assert "dem.tif" in msg and "EPSG:32633" in msg


def test_a_raster_that_does_not_cover_the_dem_names_both_extents(tmp_path):
    hm = _dem(tmp_path)
    src = _raster(tmp_path / "soil_small.tif", _halves(7, 3, n=8))  # 64 m of the DEM's 128 m
    with pytest.raises(TerrainError) as err:
        build_soil(hm, "wet", soil_file=src, dem_name="dem.tif")
    msg = str(err.value)
    assert "soil_small.tif extent (500000, 4000064, 500064, 4000128)" in msg
    assert "dem.tif extent (500000, 4000000, 500128, 4000128)" in msg


def test_nodata_under_the_dem_and_unknown_codes_are_refused(tmp_path):
    hm = _dem(tmp_path)
    data = _halves(7, 3)
    data[3, 3] = 255
    src = _raster(tmp_path / "holes.tif", data, nodata=255)
    with pytest.raises(TerrainError, match=r"holes\.tif has nodata under 16 valid DEM cells"):
        build_soil(hm, "wet", soil_file=src)
    src = _raster(tmp_path / "codes.tif", _halves(7, 50))
    with pytest.raises(
        TerrainError,
        match=r"soil type code 50 at DEM cell \(row 0, col 32\) is not in the soil table",
    ):
        build_soil(hm, "wet", soil_file=src)


def test_a_synthetic_dem_takes_a_crs_less_raster_only(tmp_path):
    hm = Heightmap.from_array(np.zeros((32, 32), np.float32), 2.0)  # posts at 0..62 m
    src = _raster(tmp_path / "local.tif", _halves(7, 3, n=8), crs=None, x0=-1.0, y0=63.0)
    layer = build_soil(hm, "wet", soil_file=src)
    assert (layer.type_code[:, :16] == 7).all() and (layer.type_code[:, 16:] == 3).all()
    geo = _raster(tmp_path / "geo.tif", _halves(7, 3, n=8), x0=-1.0, y0=63.0)
    with pytest.raises(TerrainError, match="has CRS EPSG:32633 but the DEM has CRS none"):
        build_soil(hm, "wet", soil_file=geo)


@pytest.mark.parametrize(
    ("sand", "silt", "clay", "uscs"),
    [
        (200, 300, 500, "CH"),  # clay 50 %
        (300, 450, 250, "CL"),  # fines 70 %, clay 25 %
        (200, 700, 100, "ML"),  # fines 80 %, clay 10 %
        (700, 200, 100, "SM"),  # fines 30 %
        (900, 60, 40, "SP"),  # fines 10 %
        (90, 6, 4, "SP"),  # percentages work too (normalised by the sum)
    ],
)
def test_texture_rule(sand, silt, clay, uscs):
    code = texture_to_uscs(np.array([sand]), np.array([silt]), np.array([clay]), TABLE)
    assert int(code[0]) == TABLE.code_of(uscs)


def test_texture_rasters_in_g_per_kg(tmp_path):
    hm = _dem(tmp_path)
    paths = [
        _raster(tmp_path / f"{name}.tif", _halves(left, right, np.int16))
        for name, left, right in (("sand", 200, 900), ("silt", 300, 60), ("clay", 500, 40))
    ]
    layer = build_soil(hm, "temperate", texture=tuple(paths))
    assert (layer.type_code[:, :30] == TABLE.code_of("CH")).all()
    assert (layer.type_code[:, 34:] == TABLE.code_of("SP")).all()
    with pytest.raises(ConfigError, match="not both"):
        build_soil(hm, "temperate", texture=tuple(paths), soil_file=paths[0])


def test_png_dem_round_trip_keeps_alignment(tmp_path):
    hm = Heightmap.from_array(np.zeros((16, 16), np.float32), 4.0, origin_m=(100.0, 200.0))
    write_heightmap(hm, tmp_path / "flat.png")
    back = read_heightmap(tmp_path / "flat.png")
    src = _raster(tmp_path / "s.tif", _halves(6, 2, n=4), crs=None, x0=98.0, y0=262.0, px=16.0)
    layer = build_soil(back, "temperate", soil_file=src)
    assert (layer.type_code[:, :8] == 6).all() and (layer.type_code[:, 8:] == 2).all()


def test_a_geographic_dem_aligns_in_degrees_and_not_once_resampled(tmp_path):
    z = np.random.default_rng(1).random((40, 40)).astype(np.float32)
    dem_path = _raster(tmp_path / "geo_dem.tif", z, crs="EPSG:4326", x0=10.0, y0=46.0, px=0.001)
    hm = read_heightmap(dem_path)  # metres on a tangent plane, the transform in degrees
    classes = _halves(TABLE.code_of("CL"), TABLE.code_of("GW"), n=10)
    soil = _raster(tmp_path / "geo_soil.tif", classes, crs="EPSG:4326", x0=10.0, y0=46.0, px=0.004)
    layer = build_soil(hm, "temperate", soil_file=soil)
    assert (layer.type_code[:, :20] == TABLE.code_of("CL")).all()
    assert (layer.type_code[:, 20:] == TABLE.code_of("GW")).all()
    with pytest.raises(TerrainError, match="resampled from geographic coordinates"):
        build_soil(hm.resample(20.0), "temperate", soil_file=soil)
