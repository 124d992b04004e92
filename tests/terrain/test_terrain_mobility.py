"""Footprint-aware mobility classes on analytic terrain (plane, ridge, step)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mjtestbed.enums import TerrainClass
from mjtestbed.errors import ConfigError
from mjtestbed.terrain.analysis import analyze
from mjtestbed.terrain.heightmap import Heightmap
from mjtestbed.terrain.mobility import (
    MobilityConfig,
    footprint_relief_m,
    footprint_slope_deg,
    mobility_analysis,
)

NO_GO = np.uint8(TerrainClass.NO_GO)


def _profile(z_of_x, n: int = 81, cell: float = 1.0) -> Heightmap:
    """A map whose elevation depends on x only (ridges run north-south)."""
    x = np.arange(n) * cell
    return Heightmap.from_array(np.broadcast_to(z_of_x(x), (41, n)).astype(np.float32), cell)


def test_footprint_slope_of_a_tilted_plane_is_exact_everywhere_edges_included():
    x, y = np.meshgrid(np.arange(60.0), np.arange(50.0))
    a, b = math.tan(math.radians(20.0)), math.tan(math.radians(12.0))
    hm = Heightmap.from_array((a * x + b * y).astype(np.float32), 1.0)
    expected = math.degrees(math.atan(math.hypot(a, b)))
    for method in ("plane", "max"):
        fp = footprint_slope_deg(hm, 2.45, method)
        np.testing.assert_allclose(fp, expected, atol=2e-3)
    np.testing.assert_allclose(footprint_relief_m(hm), 0.0, atol=1e-3)


def test_ridge_flanks_keep_their_slope_and_the_crest_averages_both_flanks():
    s = math.tan(math.radians(25.0))
    hm = _profile(lambda x: 50.0 - s * np.abs(x - 40.0))
    fp = footprint_slope_deg(hm, 2.45, "plane")[20]
    # Farther than the radius (2.45 m: posts up to 2 cells away) from the crest, the disk lies
    # on one flank: the flank's slope, exactly.
    assert fp[:38] == pytest.approx(25.0, abs=1e-3)
    assert fp[43:] == pytest.approx(25.0, abs=1e-3)
    # On the crest the two flanks cancel in the fit; in between the slope falls strictly.
    assert fp[40] == pytest.approx(0.0, abs=1e-3)
    assert 25.0 > fp[38] > fp[39] > fp[40]
    np.testing.assert_allclose(fp[38:43], fp[38:43][::-1], atol=1e-4)  # symmetric
    # The max method sees the flank everywhere (a clearance of the footprint radius).
    assert footprint_slope_deg(hm, 2.45, "max")[20] == pytest.approx(25.0, abs=1e-3)


def test_steep_knife_edge_ridge_is_traversable_by_points_but_no_go_by_footprint():
    # 32° flanks: NO_GO for the paper's classifier, except the crest, whose central difference
    # is 0°. A vehicle on the crest would straddle it on its hull (0.45 m clearance).
    s = math.tan(math.radians(32.0))
    hm = _profile(lambda x: 60.0 - s * np.abs(x - 40.0))
    point = analyze(hm, 30.0)
    assert point.classes[20, 40] != NO_GO
    assert np.all(point.classes[20, :39] == NO_GO)
    fp = mobility_analysis(hm, 30.0)
    assert fp.classifier == "footprint"
    assert np.all(fp.classes[20] == NO_GO)
    # The relief under the footprint at the crest: the crest stands 0.42·s·R above the plane.
    assert footprint_relief_m(hm)[20, 40] > 0.45
    # Without the relief rule, the crest's plane fit (0°) would pass: relief is what catches it.
    plane = MobilityConfig(footprint_method="plane", max_relief_m=None)
    assert mobility_analysis(hm, 30.0, mobility=plane).classes[20, 40] != NO_GO


def test_footprint_classes_close_the_corridor_cells_next_to_a_steep_face():
    # A 22° flank meets a 55° face at x = 40: point classes stop at the face, the footprint
    # classes also close the corridor cell whose footprint plane tilts past 30° onto the face
    # (x = 39: 22° + 6/34 of the face's excess, 30.3°).
    t1, t2 = math.tan(math.radians(22.0)), math.tan(math.radians(55.0))
    hm = _profile(lambda x: np.where(x < 40, t1 * x, t1 * 40 + t2 * (x - 40)))
    point = analyze(hm, 30.0)
    plane = MobilityConfig(footprint_method="plane")
    fp = mobility_analysis(hm, 30.0, mobility=plane)
    p_go = np.flatnonzero(point.classes[20] != NO_GO)
    f_go = np.flatnonzero(fp.classes[20] != NO_GO)
    assert set(f_go) < set(p_go)  # a strict subset
    assert p_go.max() == 39 and f_go.max() == 38
    assert fp.footprint_slope_deg[20, 30] == pytest.approx(22.0, abs=1e-3)
    assert fp.mobility_slope_deg is fp.footprint_slope_deg
    assert fp.slope_deg is not None and point.mobility_slope_deg is point.slope_deg
    # The default max rule keeps the whole footprint (2.45 m: 2 cells) off the face's NO_GO.
    mx = mobility_analysis(hm, 30.0)
    assert mx.footprint_method == "max"
    assert np.flatnonzero(mx.classes[20] != NO_GO).max() == p_go.max() - 2


def test_point_classifier_reproduces_the_paper_analysis_exactly():
    rng = np.random.default_rng(3)
    hm = Heightmap.from_array(rng.normal(0.0, 1.0, (60, 70)).cumsum(axis=1).astype(np.float32), 1.0)
    a = analyze(hm, 30.0, 80.0)
    b = mobility_analysis(hm, 30.0, 80.0, MobilityConfig(classifier="point"))
    np.testing.assert_array_equal(a.classes, b.classes)
    assert b.classifier == "point" and b.summary()["classifier"] == "point"
    assert mobility_analysis(hm, 30.0, 80.0).summary()["classifier"] == "footprint"


def test_nodata_and_the_map_edge_poison_the_whole_footprint():
    elev = np.zeros((30, 30), np.float32)
    hole = np.zeros((30, 30), bool)
    hole[15, 15] = True
    hm = Heightmap.from_array(elev, 1.0, nodata=hole)
    fp = mobility_analysis(hm, 30.0)
    assert np.all(fp.classes[15, 13:18] == NO_GO)
    assert fp.classes[15, 10] != NO_GO
    # Cells closer to the map edge than edge_margin_m (5 m: posts 0-4) are NO_GO.
    go = fp.classes != NO_GO
    assert not go[:5].any() and not go[-5:].any() and not go[:, :5].any() and not go[:, -5:].any()
    assert go[5, 5:12].all() and analyze(hm, 30.0).classes[0, 0] != NO_GO
    # Without the margin, the band is the footprint disk's half-width (2 posts at 2.45 m).
    narrow = mobility_analysis(hm, 30.0, mobility=MobilityConfig(edge_margin_m=0.0))
    assert not (narrow.classes[:2] != NO_GO).any() and (narrow.classes[2, 2:12] != NO_GO).all()


def test_bad_footprint_settings_name_the_field():
    hm = _profile(lambda x: 0.1 * x)
    with pytest.raises(ConfigError, match="footprint_radius_m"):
        footprint_slope_deg(hm, 0.0)
    with pytest.raises(ConfigError, match="footprint_method"):
        footprint_slope_deg(hm, 2.0, "mean")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="footprint_radius_m"):
        MobilityConfig(footprint_radius_m=-1.0)
