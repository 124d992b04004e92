"""Slope field and mobility classes: analytic cases with known answers."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from mjtestbed.enums import TerrainClass
from mjtestbed.errors import ConfigError, TerrainError
from mjtestbed.terrain.analysis import analyze, analyze_reference, classify, slope_deg
from mjtestbed.terrain.heightmap import Heightmap

NO_GO = TerrainClass.NO_GO
KEY = TerrainClass.KEY_TERRAIN
CORRIDOR = TerrainClass.MOBILITY_CORRIDOR
METHODS = ("central", "horn")


def plane(angle_deg: float, azimuth_deg: float, shape=(40, 50), cell=(1.0, 1.0), dtype=np.float32):
    """A plane rising at ``angle_deg`` toward ``azimuth_deg`` (0 = east, 90 = north)."""
    rows, cols = shape
    dx, dy = cell
    x = np.arange(cols) * dx
    y = (rows - 1 - np.arange(rows)) * dy  # row 0 north
    xx, yy = np.meshgrid(x, y)
    a = np.radians(azimuth_deg)
    z = np.tan(np.radians(angle_deg)) * (xx * np.cos(a) + yy * np.sin(a)) + 100.0
    return Heightmap.from_array(z.astype(dtype), cell)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize(
    ("angle", "azimuth", "cell"),
    [(5.0, 0.0, (1.0, 1.0)), (20.0, 90.0, (2.0, 2.0)), (29.5, 30.0, (1.0, 0.5)),
     (45.0, 135.0, (0.3, 0.3)), (60.0, 250.0, (1.5, 1.0))],
)  # fmt: skip
def test_plane_of_known_slope_everywhere_including_edges(method, dtype, angle, azimuth, cell):
    hm = plane(angle, azimuth, cell=cell, dtype=dtype)
    s = slope_deg(hm, method)
    assert s.dtype == np.float32 and s.shape == hm.shape
    assert np.all(np.isfinite(s))
    np.testing.assert_allclose(s, angle, atol=0.02)  # every cell, edges and corners included
    a = analyze(hm, method=method)
    np.testing.assert_allclose(a.slope_deg, angle, atol=0.02)
    expect_traversable = angle <= 30.0
    assert np.all(a.traversable == expect_traversable)


@pytest.mark.parametrize("method", METHODS)
def test_thresholds_just_either_side_of_slope_max(method):
    assert analyze(plane(29.9, 10.0), method=method).traversable.all()
    assert not analyze(plane(30.1, 10.0), method=method).traversable.any()
    assert analyze(plane(44.9, 0.0), 45.0, method=method).traversable.all()


def test_per_row_dx_gives_metric_slope():
    # Each row rises east at 25° in metres, z = k * c * dx[r], on a grid whose east-west spacing
    # changes per row (as a geographic grid's does). dy is made huge so that the north-south
    # difference between rows (which this construction has) does not count. With one mean
    # spacing the slope would run from atan(k * 20/25) to atan(k * 30/25) across the rows.
    rows, cols = 30, 40
    dx = np.linspace(20.0, 30.0, rows)
    k = np.tan(np.radians(25.0))
    z = k * (np.arange(cols)[None, :] * dx[:, None]) + 10.0
    hm = Heightmap(z.astype(np.float32), dx, 1e7)
    for method in METHODS:
        np.testing.assert_allclose(slope_deg(hm, method), 25.0, atol=0.01)
    # and a north-south plane on the same grid: dy alone matters
    y = (rows - 1 - np.arange(rows)) * 90.0
    hm_ns = Heightmap(np.repeat((k * y)[:, None], cols, 1).astype(np.float32), dx, 90.0)
    for method in METHODS:
        np.testing.assert_allclose(slope_deg(hm_ns, method), 25.0, atol=0.01)


def test_single_cell_of_31_degrees_in_flat_field_is_no_go_and_29_is_not():
    # Classification level, as the paper's test: one 31° cell in a 0° field.
    elev = np.full((64, 64), 100.0, np.float32)
    for steep, expect in ((31.0, 1), (29.0, 0)):
        slope = np.zeros((64, 64), np.float32)
        slope[20, 33] = steep
        classes, _ = classify(slope, elev)
        assert int((classes == NO_GO).sum()) == expect
        if expect:
            assert classes[20, 33] == NO_GO


@pytest.mark.parametrize(("steep", "n_no_go"), [(31.0, 1), (29.0, 0)])
def test_single_steep_cell_from_a_heightmap(steep, n_no_go):
    # A raised corner post of a flat map: only the corner cell sees its full slope
    # (one-sided differences |∇E| = h·√2); its neighbours see half the rise, ~16°.
    elev = np.full((16, 16), 50.0, np.float32)
    h = np.tan(np.radians(steep)) / np.sqrt(2.0)
    elev[0, 0] += h
    a = analyze(Heightmap.from_array(elev, 1.0), method="central")
    assert a.slope_deg[0, 0] == pytest.approx(steep, abs=1e-3)
    assert int((a.classes == NO_GO).sum()) == n_no_go
    assert np.sort(a.slope_deg.ravel())[-2] < 20.0


def test_interior_bump_makes_exactly_its_four_neighbours_steep():
    elev = np.zeros((21, 21), np.float32)
    elev[10, 10] = 2.0 * np.tan(np.radians(31.0))  # neighbours see (h - 0) / 2
    a = analyze(Heightmap.from_array(elev, 1.0))
    no_go = np.argwhere(a.classes == NO_GO)
    assert sorted(map(tuple, no_go)) == [(9, 10), (10, 9), (10, 11), (11, 10)]
    np.testing.assert_allclose(a.slope_deg[tuple(no_go.T)], 31.0, atol=1e-3)


def _hm_from(z: np.ndarray, nodata: np.ndarray | None = None) -> Heightmap:
    return Heightmap.from_array(z.astype(np.float32), 1.0, nodata=nodata)


@pytest.mark.parametrize("shape", [(60, 70), (400, 300)])  # the second takes the sub-sample path
@pytest.mark.parametrize("k", [0.0, 50.0, 80.0, 95.0, 100.0])
def test_key_threshold_is_the_percentile_of_valid_elevations(k, shape):
    rng = np.random.default_rng(3)
    z = rng.normal(200.0, 30.0, shape)
    nodata = rng.random(z.shape) < 0.1
    z[nodata] = -9999.0  # must not count
    hm = _hm_from(z, nodata)
    a = analyze(hm, slope_max_deg=89.9, key_percentile=k)
    expected = np.percentile(hm.elevation_m[~nodata].astype(np.float64), k)
    assert a.key_threshold_m == pytest.approx(float(expected), rel=1e-9, abs=1e-9)
    valid = ~nodata
    key = a.classes == KEY
    assert np.array_equal(key, valid & a.traversable & (hm.elevation_m >= expected))
    share = key[valid].mean()
    assert share == pytest.approx(1.0 - k / 100.0, abs=2.0 / valid.sum())


def test_key_percentile_bracket_fallback_is_exact():
    # Adversarial layout: the strided sub-sample that brackets the percentile sees only the
    # high posts, so the fast bracket misses and the exact fallback must answer.
    n = 1000
    flat = np.zeros(n * n, np.float32)
    step = max(1, flat.size // 16384)
    flat[::step] = 1000.0
    flat += np.arange(flat.size, dtype=np.float32) * 1e-4
    hm = _hm_from(flat.reshape(n, n))
    for k in (50.0, 80.0, 99.9):
        a = analyze(hm, slope_max_deg=89.9, key_percentile=k)
        assert a.key_threshold_m == pytest.approx(float(np.percentile(flat, k)), rel=1e-7)


@settings(max_examples=40, deadline=None)
@given(
    z=arrays(np.float32, st.tuples(st.integers(2, 24), st.integers(2, 24)),
             elements=st.floats(-50.0, 50.0, width=32)),
    slope_max=st.floats(1.0, 80.0),
    k=st.floats(0.0, 100.0),
    method=st.sampled_from(METHODS),
    nodata_seed=st.integers(0, 2**16),
)  # fmt: skip
def test_classes_disjoint_cover_and_follow_the_rule(z, slope_max, k, method, nodata_seed):
    nodata = np.random.default_rng(nodata_seed).random(z.shape) < 0.2
    if nodata.all():
        nodata[0, 0] = False
    hm = _hm_from(z, nodata)
    a = analyze(hm, slope_max, k, method)
    assert a.classes.dtype == np.uint8 and a.classes.shape == z.shape
    assert set(np.unique(a.classes)) <= {0, 1, 2}
    masks = [a.classes == c for c in TerrainClass]
    assert np.array_equal(sum(m.astype(int) for m in masks), np.ones(z.shape, int))
    steep = a.slope_deg > slope_max
    # NO_GO exactly where steep or nodata (cells within float rounding of θ_max excepted)
    near = np.abs(a.slope_deg - slope_max) < 1e-3
    assert np.array_equal((a.classes == NO_GO)[~near], (steep | nodata)[~near])
    assert np.all(a.classes[nodata] == NO_GO)
    trav = a.classes != NO_GO
    elev = hm.elevation_m.astype(np.float64)  # the threshold is float64, as in the kernel
    assert np.all(elev[trav & (a.classes == KEY)] >= a.key_threshold_m)
    assert np.all(elev[trav & (a.classes == CORRIDOR)] < a.key_threshold_m)
    assert sum(a.summary()["fractions"].values()) == pytest.approx(1.0)
    # the numpy path gives the same classes and the same slopes
    b = analyze(hm, slope_max, k, method, use_numba=False)
    assert np.array_equal(a.classes, b.classes)
    np.testing.assert_allclose(a.slope_deg, b.slope_deg, atol=1e-3)


def test_fused_kernel_matches_plain_numpy_reference_on_a_preset():
    from mjtestbed.terrain.presets import generate_preset

    hm = generate_preset("small_test", seed=5, size=300)
    a = analyze(hm)
    slope_ref, classes_ref = analyze_reference(hm)
    np.testing.assert_allclose(a.slope_deg, slope_ref, atol=1e-3)
    assert (a.classes != classes_ref).mean() < 1e-4  # only float ties at the thresholds


def test_nodata_is_no_go_and_excluded_from_statistics():
    rng = np.random.default_rng(0)
    z = rng.normal(0.0, 0.05, (50, 50)).astype(np.float32)
    nodata = np.zeros(z.shape, bool)
    nodata[10:20, 10:20] = True
    z[nodata] = np.nan  # NaN is allowed under the mask
    hm = _hm_from(z, nodata)
    for method in METHODS:
        a = analyze(hm, method=method)
        assert np.all(a.classes[nodata] == NO_GO)
        assert np.all(np.isfinite(a.slope_deg))
        assert a.traversable[~nodata].all()  # the fill next to voids creates no false cliffs
        s = a.summary()
        assert s["nodata_fraction"] == pytest.approx(0.04)
        assert s["fractions"]["NO_GO"] == pytest.approx(0.04)
        assert s["elevation_m"]["max"] == pytest.approx(float(np.nanmax(z)))


def test_summary_has_the_cli_keys():
    s = analyze(plane(10.0, 0.0)).summary()
    for key in ("shape", "cell_size_m", "nodata_fraction", "fractions", "slope_deg", "elevation_m"):
        assert key in s
    assert set(s["fractions"]) == {"NO_GO", "KEY_TERRAIN", "MOBILITY_CORRIDOR"}
    assert set(s["slope_deg"]) >= {"mean", "p50", "p95", "max"}
    assert set(s["elevation_m"]) == {"min", "max"}
    assert s["shape"] == [40, 50] and s["slope_deg"]["p50"] == pytest.approx(10.0, abs=0.01)


def test_bad_input_gives_clear_errors():
    z = np.zeros((5, 5), np.float32)
    z[2, 3] = np.nan
    with pytest.raises(TerrainError, match=r"non-finite values outside the nodata mask"):
        Heightmap.from_array(z, 1.0)
    with pytest.raises(TerrainError, match="every cell is nodata"):
        Heightmap.from_array(np.zeros((3, 3)), 1.0, nodata=np.ones((3, 3), bool))
    hm = plane(5.0, 0.0)
    with pytest.raises(ConfigError, match="slope_max_deg=95"):
        analyze(hm, slope_max_deg=95)
    with pytest.raises(ConfigError, match="key_percentile=101"):
        analyze(hm, key_percentile=101)
    with pytest.raises(ConfigError, match="method='sobel'"):
        analyze(hm, method="sobel")


def test_heightmap_copies_and_freezes_its_arrays_not_the_callers():
    mask = np.zeros((4, 4), bool)
    mask[0, 0] = True
    elev = np.ones((4, 4), np.float32)
    hm = Heightmap.from_array(elev, 1.0, nodata=mask)
    assert mask.flags.writeable and elev.flags.writeable  # the caller's arrays are untouched
    assert not hm.nodata.flags.writeable and not hm.elevation_m.flags.writeable
    mask[1, 1] = True
    assert not hm.nodata[1, 1]


def test_mostly_nodata_map_still_gets_an_exact_percentile():
    # A large map whose few valid cells all fall between the percentile sub-sample's stride.
    z = np.arange(600 * 600, dtype=np.float32).reshape(600, 600) * 1e-3
    nodata = np.ones(z.shape, bool)
    nodata[300:303, 300:303] = False  # none of these 9 lies on the stride of 21
    hm = _hm_from(z, nodata)
    a = analyze(hm, key_percentile=50.0)
    assert a.key_threshold_m == pytest.approx(float(np.median(z[~nodata].astype(np.float64))))
    assert np.all(a.classes[nodata] == NO_GO)
    assert a.summary()["nodata_fraction"] == pytest.approx(1.0 - 9 / 360000)
