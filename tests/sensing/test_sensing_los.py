"""Entity-to-entity line of sight on analytic terrains, and agreement with the plain reference."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import ndimage

from mjtestbed import sensing
from mjtestbed.errors import ConfigError
from mjtestbed.icd import EnvironmentState
from mjtestbed.sensing import (
    SensorParams,
    effective_range_m,
    grid,
    los,
    los_reference,
    visibility_matrix,
    visible_entities,
)
from mjtestbed.terrain.heightmap import Heightmap


def flat(n: int = 60, cell: float = 1.0) -> Heightmap:
    return Heightmap.from_array(np.full((n, n), 100.0, np.float32), cell)


def wall(n: int = 60, col: int = 30, height: float = 3.0) -> Heightmap:
    """Flat ground with a one-post-wide north-south wall at column ``col``."""
    z = np.zeros((n, n), np.float32)
    z[:, col] = height
    return Heightmap.from_array(z, 1.0)


def ridge(n: int = 101, height: float = 20.0, width: float = 6.0) -> Heightmap:
    """A Gaussian ridge running north-south along x = n/2."""
    x = np.arange(n, dtype=np.float64)
    prof = height * np.exp(-(((x - n // 2) / width) ** 2))
    return Heightmap.from_array(np.tile(prof, (n, 1)).astype(np.float32), 1.0)


def rough(n: int, seed: int, sigma: float = 3.0, amp: float = 15.0) -> Heightmap:
    r = np.random.default_rng(seed)
    a = ndimage.gaussian_filter(r.normal(size=(n, n)), sigma)
    return Heightmap.from_array((a / a.std() * amp).astype(np.float32), 1.0)


def test_flat_ground_sees_everything_in_range():
    hm = flat()
    rng = np.random.default_rng(0)
    xy = rng.uniform(0, 59, (40, 2))
    p = SensorParams(max_range_m=30.0)
    m = visibility_matrix(hm, xy, p)
    d = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
    np.testing.assert_array_equal(m, d <= 30.0)
    assert m.diagonal().all()


def test_wall_blocks_and_same_side_sees():
    hm = wall(height=3.0)
    p = SensorParams(sensor_height_m=2.0, target_height_m=1.0, max_range_m=1e4)
    xy = np.array([[10.0, 30.0], [50.0, 30.0], [20.0, 10.0]])
    m = visibility_matrix(hm, xy, p)
    assert not m[0, 1] and not m[1, 0]  # across the wall
    assert m[0, 2] and m[2, 0]  # same side
    assert not m[2, 1]


def test_sensor_height_matters():
    hm = wall(height=3.0)
    a, b = np.array([10.0, 30.0]), np.array([[50.0, 30.0]])
    low = SensorParams(sensor_height_m=2.0, target_height_m=1.0)
    # sight line from z = 8 at x = 10 to z = 1 at x = 50 is at 8 - 7 * 20/40 = 4.5 m over the wall
    high = SensorParams(sensor_height_m=8.0, target_height_m=1.0)
    assert not visible_entities(hm, a, b, low)[0]
    assert visible_entities(hm, a, b, high)[0]
    # and the taller target is seen over the wall by the low sensor: 2 + (t=0.5) * (6 - 2) = 4
    assert visible_entities(hm, a, b, SensorParams(sensor_height_m=2.0, target_height_m=6.0))[0]


def test_sight_is_asymmetric_when_heights_differ():
    xy = np.array([[10.0, 30.0], [50.0, 30.0]])
    # a tall sensor and a low target: a wall close to entity 1 hides it from 0, not 0 from it
    hm = wall(col=45, height=3.0)
    p = SensorParams(sensor_height_m=6.0, target_height_m=0.5)
    m = visibility_matrix(hm, xy, p)
    # 0 -> 1: line from 6 (x=10) to 0.5 (x=50) is at 6 - 5.5*35/40 = 1.19 at x=45: blocked
    # 1 -> 0: line from 6 (x=50) to 0.5 (x=10) is at 6 - 5.5*5/40 = 5.31 at x=45: clear
    assert not m[0, 1]
    assert m[1, 0]
    for i in range(2):
        row = visible_entities(hm, xy[i], xy, p)
        np.testing.assert_array_equal(row, m[i])


def test_ridge_hides_the_far_side():
    hm = ridge()
    p = SensorParams(sensor_height_m=2.0, target_height_m=1.0, max_range_m=1e4)
    obs = np.array([20.0, 50.0])
    targets = np.array(
        [
            [35.0, 50.0],  # near slope, facing the observer
            [50.0, 50.0],  # crest
            [65.0, 50.0],  # far slope: hidden
            [90.0, 20.0],  # far plain: hidden
            [20.0, 90.0],  # same plain, far away north
        ]
    )
    seen = visible_entities(hm, obs, targets, p)
    np.testing.assert_array_equal(seen, [True, True, False, False, True])
    # a sensor on a 40 m mast sees over the 20 m ridge to the far plain
    mast = SensorParams(sensor_height_m=40.0, target_height_m=1.0, max_range_m=1e4)
    assert visible_entities(hm, obs, targets[3:4], mast)[0]


def test_reduced_visibility_shortens_range():
    hm = flat()
    obs = np.array([5.0, 30.0])
    targets = np.array([[15.0, 30.0], [35.0, 30.0], [55.0, 30.0]])
    p = SensorParams(max_range_m=100.0)
    assert visible_entities(hm, obs, targets, p).all()
    env = EnvironmentState(
        time_of_day_h=6.0,
        visibility_m=20.0,
        fog_density=0.8,
        sun_azimuth_deg=90.0,
        sun_elevation_deg=1.0,
        threat_level="LOW",
    )
    assert effective_range_m(p, env) == 20.0
    np.testing.assert_array_equal(visible_entities(hm, obs, targets, p, env), [True, False, False])
    np.testing.assert_array_equal(visible_entities(hm, obs, targets, p, 35.0), [True, True, False])
    assert effective_range_m(SensorParams(max_range_m=10.0), env) == 10.0


def test_outside_the_map_is_not_seen_and_bad_shapes_raise():
    hm = flat()
    m = visibility_matrix(hm, np.array([[10.0, 10.0], [80.0, 10.0], [20.0, 10.0]]))
    assert m[0, 2] and not m[0, 1] and not m[1, 0] and m[1, 1]
    with pytest.raises(ConfigError, match="shape"):
        visibility_matrix(hm, np.zeros((3, 4)))
    with pytest.raises(ConfigError, match="non-finite"):
        visible_entities(hm, [np.nan, 1.0], [[1.0, 2.0]])
    with pytest.raises(ConfigError, match="visibility_m"):
        effective_range_m(SensorParams(), -1.0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_matrix_matches_plain_reference_on_random_terrain(seed):
    hm = rough(64, seed)
    rng = np.random.default_rng(seed)
    xy = rng.uniform(1, 62, (24, 2))
    # step one cell and no cap: every pair is sampled at grid resolution like the reference
    p = SensorParams(max_range_m=1e4, max_samples=4096)
    m = visibility_matrix(hm, xy, p)
    ref = np.array(
        [[i == j or los_reference(hm, xy[i], xy[j], p) for j in range(24)] for i in range(24)]
    )
    # the reference samples 4x finer: they may differ only on grazing rays
    assert (m == ref).mean() >= 0.97
    assert 0.1 < ref.mean() < 0.95  # a terrain where the answer is not trivial


def test_staged_evaluation_equals_sampling_every_point():
    """The bound and coarse passes only skip work: the answer is the all-samples one."""
    hm = rough(200, 7, sigma=6.0, amp=25.0)
    g = grid.grid_for(hm)
    rng = np.random.default_rng(3)
    n = 3000
    ends = rng.uniform(0, 199, (4, n)).astype(np.float32)
    ra, ca, rb, cb = ends
    ga = grid.bilinear(g, ra, ca)
    gb = grid.bilinear(g, rb, cb)
    heights = [(2.0, 1.0), (1.0, 2.0)]
    k = 63
    staged = los._segments_clear(g, ra, ca, rb, cb, ga, gb, k, heights)
    t = np.arange(1, k + 1, dtype=np.float32) / np.float32(k + 1)
    full = los._profile_clear(g, ra, ca, rb, cb, ga, gb, t, heights)
    for s, f in zip(staged, full, strict=True):
        np.testing.assert_array_equal(s, f)
        assert 0.05 < f.mean() < 0.95


def test_box_max_bounds_the_terrain():
    hm = rough(300, 4)
    g = grid.grid_for(hm)
    rng = np.random.default_rng(1)
    r = np.sort(rng.uniform(0, 299, (2, 500)), axis=0).astype(np.float32)
    c = np.sort(rng.uniform(0, 299, (2, 500)), axis=0).astype(np.float32)
    bound = g.box_max(r[0], r[1], c[0], c[1])
    for i in range(0, 500, 25):
        r0, r1 = math.floor(r[0, i]), math.ceil(r[1, i])
        c0, c1 = math.floor(c[0, i]), math.ceil(c[1, i])
        true = hm.elevation_m[r0 : r1 + 1, c0 : c1 + 1].max()
        assert bound[i] >= true


@pytest.mark.parametrize(("hs", "ht"), [(2.0, 1.0), (1.5, 1.5)])
def test_numba_and_numpy_paths_agree_exactly(hs, ht):
    hm = rough(300, 11, sigma=8.0, amp=30.0)
    rng = np.random.default_rng(5)
    xy = np.concatenate([rng.uniform(0, 299, (60, 2)), [[-5.0, 10.0]]])  # one off the map
    p = SensorParams(sensor_height_m=hs, target_height_m=ht, max_range_m=250.0)
    fast = visibility_matrix(hm, xy, p)
    plain = visibility_matrix(hm, xy, p, use_numba=False)
    np.testing.assert_array_equal(fast, plain)
    assert 0.05 < fast.mean() < 0.9
    assert not visible_entities(hm, xy[60], xy[:60], p).any()  # off the map: sees nothing
    for i in (0, 7, 33):
        row_fast = visible_entities(hm, xy[i], xy, p)
        np.testing.assert_array_equal(row_fast, visible_entities(hm, xy[i], xy, p, use_numba=False))
        np.testing.assert_array_equal(row_fast, fast[i])


def test_observed_manifest_drops_what_the_observer_cannot_see():
    from mjtestbed.icd import EntityKind, EntityState, ScenarioManifest, WorldBounds

    hm = wall(height=3.0)

    def ent(eid, x, y, kind=EntityKind.TRACKED_VEHICLE):
        return EntityState(id=eid, kind=kind, position_m=(x, y, 0.5))

    m = ScenarioManifest(
        scenario_id="po",
        tick=3,
        sim_time_s=0.3,
        world_bounds=WorldBounds(
            x_min_m=0, y_min_m=0, x_max_m=59, y_max_m=59, z_min_m=-5, z_max_m=20
        ),
        environment=EnvironmentState(
            time_of_day_h=12.0,
            visibility_m=1000.0,
            fog_density=0.0,
            sun_azimuth_deg=0.0,
            sun_elevation_deg=45.0,
            threat_level="LOW",
        ),
        entities=[
            ent("vehicle-0", 10, 30),
            ent("near", 20, 20),
            ent("behind", 50, 30),
            ent("goal", 55, 35, EntityKind.GOAL),
        ],
    )
    seen = sensing.observed_manifest(m, hm, "vehicle-0")
    assert [e.id for e in seen.entities] == ["vehicle-0", "near", "goal"]
    assert seen.tick == 3 and seen.validated
    with pytest.raises(ConfigError, match="observer_id"):
        sensing.observed_manifest(m, hm, "nobody")
    # a SUT that commands two units sees what either sees: "near" sees "behind" over there
    shared = sensing.observed_manifest(m, hm, ["vehicle-0", "near"])
    assert [e.id for e in shared.entities] == ["vehicle-0", "near", "goal"]
    m2 = m.model_copy(update={"entities": [*m.entities, ent("scout", 45, 30)]})
    shared = sensing.observed_manifest(m2, hm, ["vehicle-0", "scout"])
    assert [e.id for e in shared.entities] == ["vehicle-0", "near", "behind", "goal", "scout"]
    assert [e.id for e in sensing.observed_manifest(m2, hm, "vehicle-0").entities] == [
        "vehicle-0", "near", "goal"
    ]  # fmt: skip
    with pytest.raises(ConfigError, match="observer_id='nobody'"):
        sensing.observed_manifest(m, hm, ["vehicle-0", "nobody"])
