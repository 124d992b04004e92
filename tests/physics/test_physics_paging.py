"""The paged hfield: pages keep every shared post bit for bit, and a drive across many page
boundaries follows the same trajectory, contacts and speed as the whole map in one hfield."""

from __future__ import annotations

import numpy as np
import pytest

from mjtestbed.errors import PhysicsError
from mjtestbed.physics import PhysicsConfig, PhysicsWorld
from mjtestbed.physics.paging import HeightfieldPager
from mjtestbed.terrain.heightmap import Heightmap

CELL_M = 0.4
POSTS = 64  # a 25.2 m window: a page every ~13 m of travel


@pytest.fixture(scope="module")
def ao() -> Heightmap:
    """A 300 m rolling AO on 2 m posts, with a void far from the route, off the origin."""
    n = 151
    yy, xx = np.mgrid[0:n, 0:n]
    elev = (100 + 6 * np.sin(xx / 9.0) * np.cos(yy / 13.0)).astype(np.float32)
    nodata = np.zeros((n, n), bool)
    nodata[5:15, 5:15] = True
    return Heightmap.from_array(elev, 2.0, nodata=nodata, origin_m=(5000.0, -2000.0))


def _shared_posts_equal(a, b, pager: HeightfieldPager) -> bool:
    (ia, ja), (ib, jb) = a, b
    fa, fb = pager.window_field(a).hfield_data, pager.window_field(b).hfield_data
    di, dj = ib - ia, jb - ja
    n = pager.posts
    sa = fa[max(0, di) : n + min(0, di), max(0, dj) : n + min(0, dj)]
    sb = fb[max(0, -di) : n + min(0, -di), max(0, -dj) : n + min(0, -dj)]
    return sa.size > 0 and np.array_equal(sa, sb)


def _drive(world: PhysicsWorld, ticks: int):
    z, speed, contacts, pos = [], [], [], []
    for _ in range(ticks):
        world.set_twist(0, 5.0, 0.05)
        world.step(20)
        t = world.telemetry()[0]
        z.append(t.position_m[2])
        speed.append(t.speed_mps)
        contacts.append(t.wheel_contacts)
        pos.append(t.position_m)
    return np.array(z), np.array(speed), np.array(contacts), np.array(pos)


def test_driving_across_page_boundaries_matches_the_unpaged_map(ao):
    cfg = PhysicsConfig(physics_cell_size_m=CELL_M, boundary_walls=False)
    spawn = [(5000.0 + 40.0, -2000.0 + 150.0, 0.0)]
    pager = HeightfieldPager(ao, CELL_M, POSTS)
    paged = PhysicsWorld(pager.initial_field(np.array([spawn[0][:2]])), spawn, config=cfg,
                         pager=pager)  # fmt: skip
    whole = HeightfieldPager(ao, CELL_M, 751)  # the whole AO on the same lattice, one hfield
    fixed = PhysicsWorld(whole.window_field((0, 0)), spawn, config=cfg)
    ticks = 220  # 22 s, ~110 m
    z, speed, contacts, pos = _drive(paged, ticks)
    _, speed_f, contacts_f, pos_f = _drive(fixed, ticks)
    pages = pager.events
    assert len(pages) >= 6, f"only {len(pages)} pages over {np.ptp(pos[:, 0]):.0f} m"
    # every page kept the shared posts bit for bit
    assert all(_shared_posts_equal(e.before, e.after, pager) for e in pages)
    # same trajectory, contacts and speed as the unpaged map, tick by tick (to float rounding:
    # MuJoCo works in the hfield's local frame, whose origin differs between the two)
    np.testing.assert_allclose(pos, pos_f, atol=1e-4)
    np.testing.assert_array_equal(contacts, contacts_f)
    np.testing.assert_allclose(speed, speed_f, atol=1e-3)
    # and no jump at a page: the steps around pages are like every other step
    page_ticks = {min(ticks - 1, round(e.time_s / 0.1)) for e in pages}
    settled = np.arange(30, ticks)
    dz = np.abs(np.diff(z))
    assert dz[[t - 1 for t in page_ticks if t > 30]].max() <= dz[settled - 1].max()
    assert contacts[settled].min() >= 6 and speed[settled].min() > 4.5
    # the physics holds the window, not the AO (751 x 751 posts for the fixed map)
    assert paged.model.nhfielddata == POSTS * POSTS and fixed.model.nhfielddata == 751 * 751


def test_pager_refuses_what_it_cannot_follow(ao):
    pager = HeightfieldPager(ao, CELL_M, POSTS)
    with pytest.raises(PhysicsError, match=r"vehicles spread over 40.0 m, more than the paged"):
        pager.initial_field(np.array([[5040.0, -1850.0], [5080.0, -1850.0]]))
    field = pager.initial_field(np.array([[5040.0, -1850.0]]))
    walls = PhysicsConfig(physics_cell_size_m=CELL_M)  # boundary walls on: a second world geom
    with pytest.raises(PhysicsError, match=r"world body's only geom .* boundary_walls = false"):
        PhysicsWorld(field, [(5040.0, -1850.0)], config=walls, pager=pager, settle=False)
    # outside the AO and on its void the lattice is a wall
    edge = pager.window_field(pager.lattice_index_near(5002.0, -1990.0))
    x, y = np.meshgrid(*[np.arange(POSTS) * CELL_M + o for o in edge.heightmap.origin_m])
    outside = (x < 5000.0 - 1e-9) | (y < -2000.0 - 1e-9)
    assert outside.any() and np.array_equal(edge.heightmap.nodata[::-1], outside)
    void = pager.window_field(pager.lattice_index_near(5020.0, -1720.0))
    raised = void.elevation_m - void.heightmap.elevation_m
    nod = void.heightmap.nodata
    assert nod.any() and (raised[nod] > 2.0).all() and (raised[~nod] == 0.0).all()


def test_a_whole_map_too_large_for_one_hfield_is_refused_before_allocating():
    big = Heightmap.from_array(np.zeros((201, 201), np.float32), 25.0)  # 5 km on 25 m posts
    with pytest.raises(
        PhysicsError,
        match=r"whole 5 x 5 km map in one hfield is 156,275,001 posts, about 4,688 MB .* page it",
    ):
        PhysicsWorld(big, [], config=PhysicsConfig(physics_cell_size_m=0.4), settle=False)
