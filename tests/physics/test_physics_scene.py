"""The physics surface is the heightmap: MuJoCo's hfield heights, orientation and nodata walls."""

import mujoco
import numpy as np
import pytest

from mjtestbed.errors import PhysicsError
from mjtestbed.physics import PhysicsConfig, PhysicsWorld, TerrainField, build_scene
from mjtestbed.terrain.heightmap import Heightmap


def _ray_z(world: PhysicsWorld, x: float, y: float) -> float:
    """World z where a vertical ray from above first hits the terrain."""
    top = world.terrain.z_min_m + world.terrain.relief_m + 10.0
    geomid = np.zeros(1, np.int32)
    dist = mujoco.mj_ray(
        world.model,
        world.data,
        np.array([x, y, top]),
        np.array([0.0, 0.0, -1.0]),
        None,
        1,
        -1,
        geomid,
    )
    assert dist >= 0, f"ray at ({x}, {y}) missed the terrain"
    return top - dist


def _rough_map(rows=41, cols=57, cell=0.5, seed=3) -> Heightmap:
    rng = np.random.default_rng(seed)
    elev = rng.normal(0.0, 1.5, (rows, cols)).cumsum(axis=0).cumsum(axis=1) * 0.05 + 120.0
    return Heightmap.from_array(elev.astype(np.float32), cell, origin_m=(100.0, -40.0))


def test_mj_ray_matches_heightmap_within_1cm():
    hm = _rough_map()
    world = PhysicsWorld(hm, [], settle=False)
    rng = np.random.default_rng(7)
    x0, y0, x1, y1 = hm.extent_m
    xs = rng.uniform(x0 + 0.01, x1 - 0.01, 150)
    ys = rng.uniform(y0 + 0.01, y1 - 0.01, 150)
    ray = np.array([_ray_z(world, x, y) for x, y in zip(xs, ys, strict=True)])
    # MuJoCo's triangulated surface, computed from the heightmap's own samples.
    expected = world.terrain.height_at(xs, ys)
    assert np.max(np.abs(ray - expected)) < 0.01
    # At the sample posts the surface is exactly the heightmap.
    r = rng.integers(0, hm.shape[0], 100)
    c = rng.integers(0, hm.shape[1], 100)
    px, py = hm.rc_to_xy(r, c)
    posts = np.array([_ray_z(world, x, y) for x, y in zip(px, py, strict=True)])
    assert np.max(np.abs(posts - hm.elevation_m[r, c])) < 0.01


def test_asymmetric_map_lands_north_south_east_west():
    rows, cols, cell = 21, 31, 1.0
    elev = np.zeros((rows, cols), np.float32)
    elev[0, 15] = 5.0  # north edge, middle
    elev[-1, 15] = 2.0  # south edge
    elev[10, -1] = 3.0  # east edge
    elev[10, 0] = 4.0  # west edge
    hm = Heightmap.from_array(elev, cell, origin_m=(10.0, 20.0))
    world = PhysicsWorld(hm, [], settle=False)
    assert _ray_z(world, 25.0, 40.0) == pytest.approx(5.0, abs=0.01)  # north: y max
    assert _ray_z(world, 25.0, 20.0) == pytest.approx(2.0, abs=0.01)  # south: y min
    assert _ray_z(world, 40.0, 30.0) == pytest.approx(3.0, abs=0.01)  # east: x max
    assert _ray_z(world, 10.0, 30.0) == pytest.approx(4.0, abs=0.01)  # west: x min
    assert _ray_z(world, 25.0, 30.0) == pytest.approx(0.0, abs=0.01)


def test_hfield_is_normalised_with_relief_as_ez():
    hm = _rough_map()
    field = TerrainField.from_heightmap(hm)
    assert field.hfield_data.min() == 0.0 and field.hfield_data.max() == 1.0
    lo, hi = hm.valid_range_m
    assert field.relief_m == pytest.approx(hi - lo)
    assert field.hfield_size[2] == pytest.approx(hi - lo)


def test_nodata_becomes_a_wall_not_a_hole():
    elev = np.zeros((30, 30), np.float32)
    nodata = np.zeros_like(elev, bool)
    nodata[10:14, 10:14] = True
    hm = Heightmap.from_array(elev, 1.0, nodata=nodata)
    cfg = PhysicsConfig(nodata_wall_height_m=4.0)
    world = PhysicsWorld(hm, [], config=cfg, settle=False)
    x, y = hm.rc_to_xy(12, 12)
    assert _ray_z(world, float(x), float(y)) == pytest.approx(4.0, abs=0.01)
    with pytest.raises(PhysicsError, match="nodata"):
        PhysicsWorld(hm, [(float(x), float(y), 0.0)], config=cfg)


def test_resampling_to_physics_cell_size():
    hm = _rough_map(rows=21, cols=21, cell=1.0)
    field = TerrainField.from_heightmap(hm, PhysicsConfig(physics_cell_size_m=0.25))
    assert field.shape == (81, 81)
    assert field.heightmap.cell_size_m == pytest.approx((0.25, 0.25))
    # The resampled grid keeps the extent and the elevations at the original posts.
    assert field.heightmap.extent_m == pytest.approx(hm.extent_m)
    assert field.elevation_m[::4, ::4] == pytest.approx(hm.elevation_m, abs=1e-4)


def test_scene_attaches_vehicles_through_frames_with_free_joints():
    scene = build_scene(_rough_map(), 3)
    model = mujoco.MjModel.from_xml_string(scene.to_xml_string(), scene.root.get_assets())
    free = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
    assert len(free) == 3
    assert scene.vehicle_names == ["vehicle_0", "vehicle_1", "vehicle_2"]
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "vehicle_2/hull") >= 0
    assert model.nlight >= 1


def test_geographic_grid_needs_resampling():
    elev = np.zeros((11, 11), np.float32)
    hm = Heightmap(elev, np.linspace(30.0, 31.0, 11), 30.0)  # one dx per row (lat/lon grid)
    with pytest.raises(PhysicsError, match="physics_cell_size_m"):
        TerrainField.from_heightmap(hm)
    field = TerrainField.from_heightmap(hm, PhysicsConfig(physics_cell_size_m=10.0))
    assert field.heightmap.cell_size_m[0] == pytest.approx(field.heightmap.cell_size_m[1], rel=0.1)


def test_configs_load_from_toml_and_name_bad_fields(tmp_path):
    from mjtestbed.errors import ConfigError
    from mjtestbed.physics import VehicleConfig, load_config

    path = tmp_path / "platform.toml"
    path.write_text("[vehicle]\nslope_max_deg = 20.0\nmass_kg = 12000.0\n")
    cfg = load_config(VehicleConfig, path, table="vehicle")
    assert cfg.friction == pytest.approx(np.tan(np.radians(20.0 + cfg.traction_margin_deg)))
    assert cfg.track_force_limit_n == pytest.approx(1.5 * cfg.friction * 12000.0 * 9.81 / 2)
    path.write_text("[vehicle]\nslope_max_deg = -5.0\n")
    with pytest.raises(ConfigError, match=r"slope_max_deg=-5\.0"):
        load_config(VehicleConfig, path, table="vehicle")
    path.write_text("[vehicle]\nwheels = 6\n")
    with pytest.raises(ConfigError, match="wheels"):
        load_config(VehicleConfig, path, table="vehicle")
