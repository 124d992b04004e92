"""Viewshed: analytic terrains, the brute-force reference, range and visibility, nodata."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from mjtestbed.errors import ConfigError
from mjtestbed.sensing import SensorParams, viewshed, viewshed_reference
from mjtestbed.terrain.heightmap import Heightmap

FAR = SensorParams(sensor_height_m=2.0, target_height_m=1.0, max_range_m=1e6)


def smooth_random(rows: int, cols: int, seed: int, cell=(1.0, 1.0)) -> Heightmap:
    r = np.random.default_rng(seed)
    a = ndimage.gaussian_filter(r.normal(size=(rows, cols)), 3.0)
    return Heightmap.from_array((a / a.std() * 20.0).astype(np.float32), cell)


def test_flat_ground_sees_every_post_in_range():
    hm = Heightmap.from_array(np.zeros((81, 81), np.float32), 2.0, origin_m=(100.0, -50.0))
    x0, y0 = 100.0 + 40 * 2.0, -50.0 + 40 * 2.0  # centre post
    assert viewshed(hm, (x0, y0), FAR).all()
    p = SensorParams(max_range_m=30.0)
    vs = viewshed(hm, (x0, y0), p)
    rr, cc = np.mgrid[0:81, 0:81]
    expect = np.hypot((rr - 40) * 2.0, (cc - 40) * 2.0) <= 30.0
    np.testing.assert_array_equal(vs, expect)


def test_wall_casts_a_shadow():
    z = np.zeros((60, 60), np.float32)
    z[20:40, 35] = 5.0  # a 20 m wall east of the observer
    hm = Heightmap.from_array(z, 1.0)
    vs = viewshed(hm, (20.0, 29.0), FAR)  # post (30, 20)
    assert vs[30, 34] and vs[30, 35]  # up to and onto the wall
    assert not vs[30, 36:45].any()  # right behind it, straight east
    assert vs[5, 55] and vs[55, 55]  # around its ends
    assert vs[:, :30].all()  # everything west is open


def test_ridge_hides_the_far_side_and_sensor_height_matters():
    n = 101
    x = np.arange(n, dtype=np.float64)
    prof = 20.0 * np.exp(-(((x - 50) / 6.0) ** 2))
    hm = Heightmap.from_array(np.tile(prof, (n, 1)).astype(np.float32), 1.0)
    low = viewshed(hm, (20.0, 50.0), FAR)
    assert low[:, :45].all()
    assert not low[50, 60:].any()
    high = viewshed(hm, (20.0, 50.0), SensorParams(sensor_height_m=40.0, max_range_m=1e6))
    assert high[50, 80:].all()
    assert high.sum() > low.sum()


@pytest.mark.parametrize(
    ("shape", "cell", "observer_rc"),
    [
        ((41, 41), (1.0, 1.0), (20, 20)),
        ((41, 41), (1.0, 1.0), (2, 37)),
        ((33, 47), (1.0, 1.0), (30, 5)),
        ((36, 30), (2.0, 1.0), (10, 12)),
        ((40, 40), (1.0, 1.0), (0, 0)),
    ],
)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_matches_brute_force_on_small_random_grids(shape, cell, observer_rc, seed):
    hm = smooth_random(*shape, seed, cell)
    x, y = hm.rc_to_xy(*observer_rc)
    obs = (float(x) + 0.2 * cell[0], float(y) - 0.3 * cell[1])
    mast = SensorParams(sensor_height_m=6.0, target_height_m=1.0, max_range_m=1e6)
    fast = viewshed(hm, obs, mast)
    ref = viewshed_reference(hm, obs, mast)
    agree = (fast == ref).mean()
    # The sweep reads each ray's profile at its crossings of post lines (linear between the
    # two posts), and a post takes the nearest ray, not its own exact segment: the two differ
    # only on horizon edges. Documented tolerance: >= 97 % of posts.
    assert agree >= 0.97, agree
    assert 0.03 < ref.mean() < 0.97  # a terrain where the answer is not trivial
    assert fast[observer_rc]


def test_reduced_visibility_shortens_the_viewshed():
    hm = smooth_random(80, 80, 5)
    obs = (40.0, 40.0)
    areas = [viewshed(hm, obs, FAR, vis).sum() for vis in (5.0, 15.0, 30.0, 1e4)]
    assert areas == sorted(areas) and areas[0] < areas[-1]
    vs = viewshed(hm, obs, FAR, 15.0)
    r, c = np.nonzero(vs)
    x, y = hm.rc_to_xy(r, c)
    assert np.hypot(x - 40.0, y - 40.0).max() <= 15.0 + 1.0  # nearest post of the observer


def test_nodata_is_never_visible_and_observer_outside_raises():
    z = np.zeros((30, 30), np.float32)
    nod = np.zeros((30, 30), bool)
    nod[5:10, 5:10] = True
    hm = Heightmap.from_array(z, 1.0, nodata=nod)
    vs = viewshed(hm, (15.0, 15.0), FAR)
    assert not vs[nod].any() and vs[~nod].all()
    with pytest.raises(ConfigError, match="outside"):
        viewshed(hm, (-5.0, 15.0), FAR)


def test_large_grid_is_consistent_with_reference_samples():
    """On a 600 x 600 map, a sample of posts agrees with their exact segments."""
    hm = smooth_random(600, 600, 9)
    obs = (150.0, 420.0)
    vs = viewshed(hm, obs, FAR)
    rng = np.random.default_rng(0)
    from mjtestbed.sensing import los_reference

    idx = rng.integers(0, 600, (300, 2))
    x, y = hm.rc_to_xy(idx[:, 0], idx[:, 1])
    ox, oy = hm.rc_to_xy(*np.rint(hm.xy_to_rc(*obs)))
    ref = np.array(
        [
            los_reference(hm, (float(ox), float(oy)), (float(a), float(b)), FAR)
            for a, b in zip(x, y, strict=True)
        ]
    )
    assert (vs[idx[:, 0], idx[:, 1]] == ref).mean() >= 0.95
