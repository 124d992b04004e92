"""`mjtestbed vehicle climb|gradeability` and `mjtestbed scene export` as a user runs them."""

import json
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from mjtestbed.physics import TerrainField
from mjtestbed.physics.climb import gradeability
from mjtestbed.terrain.heightmap import Heightmap
from mjtestbed.terrain.io import read_heightmap, write_heightmap


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "mjtestbed", *args], capture_output=True, text=True, timeout=120
    )


def test_vehicle_climb_json():
    res = _cli("vehicle", "climb", "--slope-deg", "20", "--json")
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["climbed"] is True
    assert out["distance_m"] > 10.0
    assert 0.0 <= out["mean_slip"] < 0.2
    assert 20.0 < out["max_pitch_deg"] < 30.0


def test_gradeability_is_at_least_slope_max_and_below_slope_max_plus_2():
    # The 2° traction margin (issue 20): what the classes call traversable can be climbed,
    # θ_max + 2° cannot.
    res = gradeability(tol_deg=0.5)
    assert 30.0 <= res["max_climbable_deg"] < 32.0
    assert res["error_deg"] == pytest.approx(res["max_climbable_deg"] - 30.0)


def _ray_heights(model, data, xs, ys):
    out = []
    geomid = np.zeros(1, np.int32)
    for x, y in zip(xs, ys, strict=True):
        top = 1e4
        d = mujoco.mj_ray(
            model, data, np.array([x, y, top]), np.array([0.0, 0.0, -1.0]), None, 1, -1, geomid
        )
        assert d >= 0
        out.append(top - d)
    return np.array(out)


def test_scene_export_preset_loads_alone_and_matches_heightmap(tmp_path):
    out = tmp_path / "scene"
    res = _cli(
        "scene",
        "export",
        "--preset",
        "small_test",
        "--seed",
        "2",
        "--size",
        "48",
        "--out",
        str(out),
    )
    assert res.returncode == 0, res.stderr
    for name in ("scene.xml", "terrain.bin", "heightmap.npy", "heightmap.json"):
        assert (out / name).is_file()
    meta = json.loads((out / "heightmap.json").read_text())
    elev = np.load(out / "heightmap.npy")
    assert elev.shape == (meta["rows"], meta["cols"]) == (48, 48)
    assert {"dx_m", "dy_m", "origin_m", "extent_m"} <= meta.keys()
    # The folder is self-contained: MuJoCo loads scene.xml from its own path.
    model = mujoco.MjModel.from_xml_path(str(out / "scene.xml"))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    hm = Heightmap.from_array(elev, (meta["dx_m"], meta["dy_m"]), origin_m=meta["origin_m"])
    field = TerrainField.from_heightmap(hm)
    rng = np.random.default_rng(0)
    x0, y0, x1, y1 = hm.extent_m
    xs, ys = rng.uniform(x0, x1, 120), rng.uniform(y0, y1, 120)
    ray = _ray_heights(model, data, xs, ys)
    assert np.max(np.abs(ray - field.height_at(xs, ys))) < 0.01
    # Row 0 of heightmap.npy is north: the ray at the north-west post sees elev[0, 0].
    assert _ray_heights(model, data, [x0 + 1e-6], [y1 - 1e-6])[0] == pytest.approx(
        float(elev[0, 0]), abs=0.01
    )
    # The exported vehicle stands on the surface (it may slide where the centre is steep):
    # a second of physics, axle a wheel radius above the ground, no warnings.
    mujoco.mj_step(model, data, nstep=200)
    x, y, z = data.qpos[:3]
    assert 0.1 < z - field.height_at(x, y) < 0.6
    assert all(data.warning[i].number == 0 for i in range(len(data.warning)))


def test_scene_export_from_file_with_resampling(tmp_path):
    rng = np.random.default_rng(1)
    elev = (rng.normal(size=(21, 31)).cumsum(axis=1) * 0.2).astype(np.float32)
    src = tmp_path / "dem.npy"
    write_heightmap(Heightmap.from_array(elev, 2.0, origin_m=(500.0, 800.0)), src)
    out = tmp_path / "scene"
    res = _cli(
        "scene",
        "export",
        str(src),
        "--physics-cell",
        "0.5",
        "--no-vehicle",
        "--json",
        "--out",
        str(out),
    )
    assert res.returncode == 0, res.stderr
    meta = json.loads(res.stdout)
    assert (meta["rows"], meta["cols"]) == (81, 121)
    assert meta["dx_m"] == pytest.approx(0.5) and meta["vehicles"] == 0
    back = read_heightmap(out / "heightmap.npy")
    assert back.origin_m == pytest.approx((500.0, 800.0))
    assert back.shape == (81, 121)
    model = mujoco.MjModel.from_xml_path(str(out / "scene.xml"))
    assert model.hfield_nrow[0] == 81 and model.hfield_ncol[0] == 121


def test_scene_export_needs_exactly_one_source(tmp_path):
    res = _cli("scene", "export", "--out", str(tmp_path / "x"))
    assert res.returncode == 2
    assert "exactly one of SOURCE" in res.stderr


def test_export_with_nodata_writes_nan_and_a_wall(tmp_path):
    from mjtestbed.physics.export import export_scene

    elev = np.full((30, 40), 10.0, np.float32)
    nodata = np.zeros(elev.shape, bool)
    nodata[5:8, 30:34] = True
    hm = Heightmap.from_array(elev, 1.0, nodata=nodata)
    meta = export_scene(hm, tmp_path, spawns=[(15.0, 15.0, 0.0)])
    assert meta["nodata_cells"] == 12
    saved = np.load(tmp_path / "heightmap.npy")
    assert np.isnan(saved[nodata]).all() and (saved[~nodata] == 10.0).all()
    back = read_heightmap(tmp_path / "heightmap.npy")
    assert (back.nodata == nodata).all()
    model = mujoco.MjModel.from_xml_path(str(tmp_path / "scene.xml"))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    x, y = hm.rc_to_xy(6, 31)
    assert _ray_heights(model, data, [x], [y])[0] == pytest.approx(14.0, abs=0.01)  # 4 m wall
