"""Rejection-free sampling: admissibility, clearance, connectivity, clear errors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from mjtestbed.enums import TerrainClass
from mjtestbed.errors import ConfigError, SamplingError
from mjtestbed.terrain.analysis import analyze
from mjtestbed.terrain.heightmap import Heightmap
from mjtestbed.terrain.presets import generate_preset
from mjtestbed.terrain.sampling import TerrainSampler, uniform_random

NO_GO = TerrainClass.NO_GO
KEY = TerrainClass.KEY_TERRAIN
CORRIDOR = TerrainClass.MOBILITY_CORRIDOR


@pytest.fixture(scope="module")
def relief():
    hm = generate_preset("high_relief", seed=4, size=400)
    return hm, analyze(hm)


def _nearest_cell(hm: Heightmap, x, y):
    row, col = hm.xy_to_rc(x, y)
    return np.rint(row).astype(int), np.rint(col).astype(int)


@pytest.mark.parametrize(
    ("classes", "clearance_m"),
    [((CORRIDOR, KEY), 0.0), ((KEY,), 0.0), ((CORRIDOR,), 2.0), ((CORRIDOR, KEY), 3.0)],
)
def test_ten_thousand_draws_are_all_admissible(relief, classes, clearance_m):
    hm, a = relief
    sampler = TerrainSampler(hm, a, clearance_m=clearance_m)
    pts = sampler.sample(10_000, classes, rng=123)
    assert len(pts) == 10_000
    # the reported cell is the cell the point lies in, and its class is admissible
    r, c = _nearest_cell(hm, pts.x_m, pts.y_m)
    assert np.array_equal(r, pts.row) and np.array_equal(c, pts.col)
    assert np.all(np.isin(a.classes[r, c], [int(k) for k in classes]))
    assert np.array_equal(pts.cls, a.classes[r, c])
    assert np.all(hm.contains(pts.x_m, pts.y_m))
    assert np.all(a.slope_at(pts.x_m, pts.y_m) <= a.slope_max_deg)
    if clearance_m:
        # distance from each point to every NO_GO cell centre and to the map edge
        no_go_xy = np.column_stack(hm.rc_to_xy(*np.nonzero(a.classes == NO_GO)))
        from scipy.spatial import cKDTree

        d, _ = cKDTree(no_go_xy).query(pts.xy_m)
        assert d.min() >= clearance_m
        x0, y0, x1, y1 = hm.extent_m
        edge = np.minimum.reduce([pts.x_m - x0, x1 - pts.x_m, pts.y_m - y0, y1 - pts.y_m])
        assert edge.min() + hm.cell_size_m[0] >= clearance_m


def test_sampling_is_uniform_over_admissible_cells():
    # On a flat map every cell is admissible: the west third of the columns gets a third of
    # the points (uniform over flat indices of the mask).
    z = np.zeros((30, 30), np.float32)
    hm = Heightmap.from_array(z, 1.0)
    a = analyze(hm)
    sampler = TerrainSampler(hm, a)
    pts = sampler.sample(30_000, rng=9)
    left = (pts.col < 10).mean()
    assert left == pytest.approx(10 / 30, abs=0.015)
    # and the jitter fills the cell, not just its centre
    frac = pts.x_m - np.rint(pts.x_m)
    assert frac.min() < -0.45 and frac.max() > 0.45


def test_same_seed_same_points(relief):
    hm, a = relief
    s = TerrainSampler(hm, a)
    p1, p2 = s.sample(100, rng=5), s.sample(100, rng=np.random.default_rng(5))
    assert np.array_equal(p1.x_m, p2.x_m) and np.array_equal(p1.y_m, p2.y_m)
    assert not np.array_equal(p1.x_m, s.sample(100, rng=6).x_m)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), min_distance=st.sampled_from([0.0, 10.0, 40.0]))
def test_start_and_goal_are_connected(relief, seed, min_distance):
    hm, a = relief
    sampler = TerrainSampler(hm, a, clearance_m=1.0)
    start, goal = sampler.start_goal(rng=seed, min_distance_m=min_distance)
    labels = sampler.component_labels
    rs, cs = _nearest_cell(hm, *start)
    rg, cg = _nearest_cell(hm, *goal)
    assert labels[rs, cs] > 0 and labels[rs, cs] == labels[rg, cg]
    assert a.classes[rs, cs] == CORRIDOR and a.classes[rg, cg] == KEY
    assert np.hypot(goal[0] - start[0], goal[1] - start[1]) >= min_distance
    # independent check of connectivity: a flood fill of the traversable mask from the start
    lab, _ = ndimage.label(a.traversable)
    assert lab[rs, cs] == lab[rg, cg]


def _two_islands():
    """A flat map split by a NO_GO wall: west low (corridor only), east high (key terrain)."""
    z = np.zeros((40, 60), np.float32)
    z[:, 30:] = 5.0  # the east half is higher: it holds the key terrain
    z[:, 28:30] = 40.0  # a ridge: columns 27-30 are steep
    hm = Heightmap.from_array(z, 1.0)
    return hm, analyze(hm, key_percentile=60.0)


def test_start_goal_never_crosses_a_no_go_wall():
    hm, a = _two_islands()
    assert np.all(a.classes[:, 27:31] == NO_GO)  # the wall
    sampler = TerrainSampler(hm, a)
    with pytest.raises(SamplingError, match="one connected component"):
        sampler.start_goal(rng=0)  # corridor is only west, key terrain only east
    # key terrain to key terrain works, and stays east
    start, goal = sampler.start_goal(rng=1, start_classes=(KEY,), goal_classes=(KEY,))
    assert start[0] > 30 and goal[0] > 30


def test_min_distance_that_cannot_be_met_is_an_error(relief):
    hm, a = relief
    with pytest.raises(SamplingError, match="min_distance_m=5000"):
        TerrainSampler(hm, a).start_goal(rng=0, min_distance_m=5000.0)


def test_empty_admissible_set_is_a_clear_error_not_a_loop():
    hm = Heightmap.from_array(np.zeros((20, 20), np.float32), 1.0)
    a = analyze(hm, key_percentile=100.0)  # flat: every cell is key terrain (E >= max)
    sampler = TerrainSampler(hm, a)
    with pytest.raises(SamplingError) as info:
        sampler.sample(5, classes=(NO_GO,))
    msg = str(info.value)
    assert "classes=NO_GO" in msg and "slope_max_deg=30" in msg and "clearance_m=0" in msg
    with pytest.raises(SamplingError, match="clearance_m=50"):
        TerrainSampler(hm, a, clearance_m=50.0).sample(1)
    with pytest.raises(ConfigError, match="clearance_m=-1"):
        TerrainSampler(hm, a, clearance_m=-1.0)
    with pytest.raises(ConfigError, match="not a TerrainClass"):
        sampler.sample(1, classes=("ROAD",))


def test_uniform_random_baseline_fails_at_the_no_go_share(relief):
    hm, a = relief
    pts = uniform_random(hm, 4000, rng=3, analysis=a)
    assert np.all(hm.contains(pts.x_m, pts.y_m))
    fail = float((pts.cls == NO_GO).mean())
    p = 1.0 - a.c_free
    assert abs(fail - p) < 4 * np.sqrt(p * (1 - p) / 4000)
    # terrain-aware sampling on the same map: zero failures
    aware = TerrainSampler(hm, a).sample(4000, rng=3)
    assert not np.any(aware.cls == NO_GO)
    # records for the CLI / JSON
    rec = pts.to_records()[0]
    assert set(rec) == {"x_m", "y_m", "row", "col", "cls"}


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    relief=st.floats(0.5, 40.0),
    clearance=st.sampled_from([0.0, 1.0, 2.5]),
    classes=st.sampled_from([(CORRIDOR,), (KEY,), (CORRIDOR, KEY), (NO_GO,)]),
    cell=st.sampled_from([0.5, 1.0, 2.0]),
)
def test_any_map_any_request_gives_admissible_points_or_a_clear_error(
    seed, relief, clearance, classes, cell
):
    from mjtestbed.terrain.noise import fractal_perlin

    z = relief * fractal_perlin((40, 50), cell_size_m=cell, scale_m=20.0, octaves=3, rng=seed)
    hm = Heightmap.from_array(z.astype(np.float32), cell)
    a = analyze(hm)
    sampler = TerrainSampler(hm, a, clearance_m=clearance)
    try:
        pts = sampler.sample(500, classes, rng=seed)
    except SamplingError as exc:
        assert sampler.n_admissible(classes) == 0
        assert "classes=" in str(exc) and f"clearance_m={clearance:g}" in str(exc)
        return
    r, c = _nearest_cell(hm, pts.x_m, pts.y_m)
    assert np.all(np.isin(a.classes[r, c], [int(k) for k in classes]))
    if clearance and NO_GO not in classes:
        assert np.all(sampler.clearance_field_m[r, c] >= clearance)
