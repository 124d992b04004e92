"""The soil layer and the soil-aware classes: seeded, correlated with the terrain, opt-in."""

from __future__ import annotations

import numpy as np
import pytest

from mjtestbed.enums import TerrainClass
from mjtestbed.errors import ConfigError, TerrainError
from mjtestbed.terrain.analysis import analyze
from mjtestbed.terrain.heightmap import Heightmap
from mjtestbed.terrain.presets import generate_preset
from mjtestbed.terrain.soil import (
    CAUSES,
    SOIL_SPAWN_KEY,
    analyze_soil,
    build_soil,
    layer_from_codes,
    load_soil_table,
    procedural_soil,
    soil_rng,
    tracked_vehicle_figures,
)
from mjtestbed.terrain.soil.nrmm import gradeability_deg

TABLE = load_soil_table()
VEHICLE = tracked_vehicle_figures()


def _valley(n: int = 128) -> Heightmap:
    """A V valley running north-south down the middle column, falling gently to the south."""
    x = np.arange(n, dtype=np.float64)
    z = 0.25 * np.abs(x - n // 2)[None, :] + 0.02 * (n - np.arange(n))[:, None]
    return Heightmap.from_array(z.astype(np.float32), 1.0)


def _plane(slope_deg: float, n: int = 48) -> Heightmap:
    z = np.tan(np.radians(slope_deg)) * np.arange(n, dtype=np.float64)[None, :].repeat(n, 0)
    return Heightmap.from_array(z.astype(np.float32), 1.0)


def _codes(hm: Heightmap, name: str) -> np.ndarray:
    return np.full(hm.shape, TABLE.code_of(name), np.uint8)


def test_procedural_soil_is_byte_identical_for_a_seed():
    hm = generate_preset("small_test", seed=3)
    a = procedural_soil(hm, TABLE, "temperate", soil_rng(3))
    b = procedural_soil(hm, TABLE, "temperate", soil_rng(3))
    c = procedural_soil(hm, TABLE, "temperate", soil_rng(4))
    for name in ("type_code", "wetness", "rci"):
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes()
    assert a.type_code.tobytes() != c.type_code.tobytes()
    # the counts the kernels keep are the rasters' own
    assert np.array_equal(a.type_counts, np.bincount(a.type_code.ravel(), minlength=256))
    result = analyze_soil(analyze(hm), a.with_wetness(np.ones(hm.shape, np.float32)))
    counts = np.bincount(result.soil.cause.ravel(), minlength=len(CAUSES))
    assert np.array_equal(result.soil.cause_counts, counts) and counts[3] > 0


def test_soil_stream_is_the_next_scenario_stream():
    from mjtestbed.kernel.scenario import STREAMS

    assert SOIL_SPAWN_KEY == len(STREAMS)
    child = np.random.SeedSequence(9).spawn(len(STREAMS) + 1)[-1]
    assert soil_rng(9).integers(1 << 30) == np.random.default_rng(child).integers(1 << 30)


def test_valleys_are_wetter_and_finer_than_ridges():
    hm = _valley()
    layer = procedural_soil(hm, TABLE, "temperate", 0)
    n = hm.shape[1]
    valley = np.zeros(hm.shape, bool)
    valley[:, n // 2 - 6 : n // 2 + 7] = True
    ridge = np.zeros(hm.shape, bool)
    ridge[:, :12] = ridge[:, -12:] = True
    assert layer.wetness[valley].mean() > layer.wetness[ridge].mean() + 0.1
    fine = np.isin(layer.type_code, [TABLE.code_of("CH"), TABLE.code_of("CL")])
    coarse = np.isin(layer.type_code, [TABLE.code_of(t) for t in ("rock", "GW", "SP")])
    assert fine[valley].mean() > 0.5 > fine[ridge].mean()
    assert coarse[ridge].mean() > coarse[valley].mean()


@pytest.mark.parametrize("climate", ["arid", "temperate", "wet"])
def test_climate_sets_shares_and_wetness(climate):
    hm = generate_preset("rolling", seed=1, size=256)
    layer = procedural_soil(hm, TABLE, climate, 1)
    fr = layer.type_fractions()
    for name, share in TABLE.climate(climate).type_shares.items():
        assert fr[name] == pytest.approx(share, abs=0.02)
    assert (layer.wetness >= 0).all() and (layer.wetness <= 1).all()
    assert layer.wetness.mean() == pytest.approx(TABLE.climate(climate).wetness_base, abs=0.05)


def test_no_soil_keeps_the_papers_analysis():
    hm = generate_preset("small_test", seed=3)
    plain = analyze(hm)
    assert plain.soil is None and "soil" not in plain.summary()
    # firm ground (rock everywhere, any moisture) never changes a class
    rock = layer_from_codes(hm, _codes(hm, "rock"), TABLE, "wet", "test").with_wetness(
        np.ones(hm.shape, np.float32)
    )
    soiled = analyze_soil(plain, rock)
    assert np.array_equal(soiled.classes, plain.classes)
    summary, base = soiled.summary(), plain.summary()
    assert {k: v for k, v in summary.items() if k != "soil"} == base
    causes = summary["soil"]["no_go_by_cause"]
    assert causes["soil_strength"] == causes["soil_slope"] == 0.0
    assert causes["slope"] == pytest.approx(base["fractions"]["NO_GO"])


def test_wet_fat_clay_is_no_go_and_dry_fat_clay_is_not():
    hm = _plane(12.0)
    plain = analyze(hm)
    assert (plain.classes != TerrainClass.NO_GO).all()
    clay = layer_from_codes(hm, _codes(hm, "CH"), TABLE, "temperate", "test")
    wet = analyze_soil(plain, clay.with_wetness(np.ones(hm.shape, np.float32)))
    dry = analyze_soil(plain, clay.with_wetness(np.zeros(hm.shape, np.float32)))
    assert (wet.classes == TerrainClass.NO_GO).all()
    assert (wet.soil.cause == CAUSES.index("soil_strength")).all()
    assert np.array_equal(dry.classes, plain.classes)
    # and rain does it: a dry clay corridor after a night of rain
    rained = clay.with_wetness(np.zeros(hm.shape, np.float32)).after_weather([12.0] * 10, 1.0)
    assert (analyze_soil(plain, rained).classes == TerrainClass.NO_GO).all()


def test_slope_no_go_follows_the_gradeability_on_the_soil():
    slope = 21.0  # saturated silt carries the vehicle up ~20.3 deg, dry silt up to theta_max
    hm = _plane(slope)
    plain = analyze(hm)
    silt = layer_from_codes(hm, _codes(hm, "ML"), TABLE, "temperate", "test")
    outcomes = set()
    for wetness in np.linspace(0.0, 1.0, 41):
        layer = silt.with_wetness(np.full(hm.shape, wetness, np.float32))
        result = analyze_soil(plain, layer)
        x = float(layer.rci[0, 0]) - VEHICLE.vci1
        expected = bool(x < 0 or gradeability_deg(x, VEHICLE.contact_pressure_psi, 30.0) < slope)
        inner = result.classes[2:-2, 2:-2]
        assert (inner == TerrainClass.NO_GO).all() == expected
        assert (inner != TerrainClass.NO_GO).all() == (not expected)
        outcomes.add(expected)
    assert outcomes == {True, False}


def test_wet_silt_stops_a_climb_that_dry_silt_allows():
    hm = _plane(21.0)
    silt = layer_from_codes(hm, _codes(hm, "ML"), TABLE, "temperate", "test")
    wet = analyze_soil(analyze(hm), silt.with_wetness(np.ones(hm.shape, np.float32)))
    dry = analyze_soil(analyze(hm), silt.with_wetness(np.zeros(hm.shape, np.float32)))
    assert (wet.soil.cause[2:-2, 2:-2] == CAUSES.index("soil_slope")).all()
    assert (dry.soil.cause == 0).all()
    grade = wet.soil.gradeability_by_type()["types"]["ML"]
    assert grade["dry"] == 30.0 and grade["saturated"] < 21.0 < grade["dry"]


def test_layer_errors_name_the_rule():
    hm = _plane(5.0, 16)
    with pytest.raises(
        TerrainError, match=r"code 99 at DEM cell \(row 0, col 0\) is not in the soil table"
    ):
        layer_from_codes(hm, np.full(hm.shape, 99, np.uint8), TABLE, "wet", "test")
    with pytest.raises(TerrainError, match="shape"):
        layer_from_codes(hm, np.ones((4, 4), np.uint8), TABLE, "wet", "test")
    with pytest.raises(ConfigError, match="climate='monsoon' is unknown"):
        build_soil(hm, "monsoon")
    with pytest.raises(ConfigError, match="paper"):
        build_soil(hm, "paper")


def test_nodata_cells_have_no_soil():
    z = np.random.default_rng(0).random((40, 40)).astype(np.float32)
    nodata = np.zeros(z.shape, bool)
    nodata[10:20, 5:9] = True
    hm = Heightmap.from_array(z, 1.0, nodata=nodata)
    layer = procedural_soil(hm, TABLE, "wet", 2)
    assert (layer.type_code[nodata] == 0).all() and (layer.type_code[~nodata] > 0).all()
    result = analyze_soil(analyze(hm), layer)
    assert (result.soil.cause[nodata] == CAUSES.index("nodata")).all()
    # a map whose summary sample (every 4th row and column) falls on nodata only
    tiny_nodata = np.zeros((6, 6), bool)
    tiny_nodata[::4, ::4] = True
    tiny = Heightmap.from_array(z[:6, :6], 1.0, nodata=tiny_nodata)
    s = analyze_soil(analyze(tiny), procedural_soil(tiny, TABLE, "wet", 2)).summary()["soil"]
    assert 0.0 <= s["wetness"]["p50"] <= 1.0


def test_the_sampler_sees_the_soil_classes():
    from mjtestbed.terrain.sampling import TerrainSampler

    hm = generate_preset("rolling", seed=2, size=200)
    layer = procedural_soil(hm, TABLE, "wet", 2).after_weather([20.0] * 6, 1.0)
    result = analyze_soil(analyze(hm), layer)
    assert result.soil.no_go_by_cause()["soil_strength"] > 0.05
    pts = TerrainSampler(hm, result).sample(2000, ("MOBILITY_CORRIDOR", "KEY_TERRAIN"), rng=0)
    assert (result.soil.cause[pts.row, pts.col] == 0).all()
    assert (layer.rci[pts.row, pts.col] >= VEHICLE.vci1).all()


def test_footprint_classes_read_the_footprint_slope():
    from mjtestbed.terrain.mobility import mobility_analysis

    hm = generate_preset("rolling", seed=4, size=160)
    foot = mobility_analysis(hm)  # the footprint classes episodes plan on
    assert foot.footprint_slope_deg is not None
    silt = layer_from_codes(hm, _codes(hm, "ML"), TABLE, "wet", "test")
    result = analyze_soil(foot, silt.with_wetness(np.ones(hm.shape, np.float32)))
    grade = float(
        gradeability_deg(
            float(result.soil.layer.rci[0, 0]) - VEHICLE.vci1, VEHICLE.contact_pressure_psi
        )
    )
    moved = result.soil.cause == CAUSES.index("soil_slope")
    assert moved.any()
    assert (foot.footprint_slope_deg[moved] > grade).all()
    assert (foot.footprint_slope_deg[result.soil.cause == 0] <= grade).all()


def test_a_bad_soil_table_names_the_field(tmp_path):
    from mjtestbed.terrain.soil.table import default_table_path

    path = tmp_path / "t.toml"
    src = default_table_path().read_text(encoding="utf-8")
    path.write_text(src.replace("rock = 0.20, GW = 0.20", "rock = 0.50, GW = 0.20"))
    with pytest.raises(ConfigError, match=r"climates\.arid.*type_shares sum to 1\.3"):
        load_soil_table(path)
    path.write_text(src.replace("ci_saturated = 30.0", "ci_saturated = -30.0"))
    with pytest.raises(ConfigError, match=r"types\.CH\.ci_saturated=-30\.0"):
        load_soil_table(path)


def test_soil_no_go_gets_the_footprint_margin_of_the_slope_classes():
    # Flat rock with a 4 x 4 bog of saturated fat clay in the middle (RCI < VCI1). The footprint
    # classifier keeps a GO cell's whole footprint (radius 2.45 m) off slope NO_GO; it keeps it
    # off soil NO_GO too. The point classifier judges each cell alone.
    from scipy import ndimage

    from mjtestbed.terrain.mobility import MobilityConfig, _disk, mobility_analysis

    hm = _plane(0.0, 40)
    codes = _codes(hm, "rock")
    codes[18:22, 18:22] = TABLE.code_of("CH")
    layer = layer_from_codes(hm, codes, TABLE, "wet", "test").with_wetness(
        np.ones(hm.shape, np.float32)
    )
    bog = codes == TABLE.code_of("CH")
    fp = analyze_soil(mobility_analysis(hm), layer)
    near = ndimage.binary_dilation(bog, structure=_disk(2.45, 1.0, 1.0)) & ~bog
    assert (fp.soil.cause[bog] == CAUSES.index("soil_strength")).all()
    assert (fp.soil.cause[near] == CAUSES.index("soil_margin")).all()
    assert (fp.classes[near] == TerrainClass.NO_GO).all()
    inner = np.zeros(hm.shape, bool)
    inner[6:-6, 6:-6] = True  # inside the map-edge band
    assert (fp.classes[inner & ~bog & ~near] != TerrainClass.NO_GO).all()
    counts = np.bincount(fp.soil.cause.ravel(), minlength=len(CAUSES))
    assert np.array_equal(fp.soil.cause_counts, counts)
    assert fp.soil.no_go_by_cause()["soil_margin"] == pytest.approx(near.sum() / bog.size)
    point = analyze_soil(mobility_analysis(hm, mobility=MobilityConfig(classifier="point")), layer)
    assert np.array_equal(point.classes == TerrainClass.NO_GO, bog)
