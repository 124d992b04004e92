"""rerun recordings: they verify, repeat byte-for-byte in content, and carry the manifests."""

from __future__ import annotations

import itertools
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mjtestbed.kernel import EnvironmentLogicKernel, run_episode
from mjtestbed.recording.recorder import MANIFEST_PATH, read_manifests

RERUN = str(Path(sys.executable).with_name("rerun"))


def _rerun(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([RERUN, *args], capture_output=True, text=True, check=False, timeout=120)


def test_recording_verifies_and_repeats_equal(base_config, rerun_home, tmp_path):
    a, b, c = (tmp_path / f"{n}.rrd" for n in "abc")
    sa = run_episode(base_config, 4, record=a)
    sb = run_episode(base_config, 4, record=b)
    run_episode(base_config, 5, record=c)
    assert sa == sb
    assert _rerun("rrd", "verify", str(a)).returncode == 0
    same = _rerun("rrd", "compare", str(a), str(b))
    assert same.returncode == 0, same.stderr
    assert _rerun("rrd", "compare", str(a), str(c)).returncode != 0  # compare does see changes


def test_recording_holds_each_tick_manifest_as_json(base_config, rerun_home, tmp_path):
    path = tmp_path / "ep.rrd"
    kernel_manifests = []

    def keep(rec):
        kernel_manifests.append(rec.manifest.to_json())

    summary = run_episode(base_config, 2, record=path, on_tick=keep)
    texts = read_manifests(path)
    assert len(texts) == summary.ticks + 1  # tick 0 .. last
    assert texts[1:] == kernel_manifests
    ticks = [json.loads(t)["tick"] for t in texts]
    assert ticks == list(range(summary.ticks + 1))
    assert MANIFEST_PATH == "world/manifest"


def test_recording_entities_and_media_type(base_config, rerun_home, tmp_path):
    from rerun.chunk import RrdReader

    path = tmp_path / "ep.rrd"
    run_episode(base_config.override({"mission.max_ticks": 30}), 1, record=path)
    paths = {}
    for chunk in RrdReader(str(path)).stream().to_chunks():
        paths.setdefault(str(chunk.entity_path), []).append(chunk)
    for want in (
        "/world/terrain",
        "/map/classes",
        "/map/elevation",
        "/world/vehicle/0",
        "/world/vehicle/0/hull",
        "/world/trail/0",
        "/vehicle/0/fuel_pct",
        "/vehicle/0/slope_deg",
        "/vehicle/0/speed_mps",
        "/vehicle/0/slip_left",
        "/episode/config",
        "/episode/seed",
        "/world/manifest",
    ):
        assert want in paths, want
    batch = paths["/world/manifest"][0].to_record_batch()
    media = batch.column("TextDocument:media_type").to_pylist()
    assert media[0] == ["application/json"]
    seed = paths["/episode/seed"][0].to_record_batch().column("TextDocument:text").to_pylist()
    assert json.loads(seed[0][0])["seed"] == 1


def test_recorded_quaternion_is_xyzw(base_config, rerun_home, tmp_path):
    from rerun.chunk import RrdReader

    path = tmp_path / "ep.rrd"
    k = EnvironmentLogicKernel(base_config, 3)
    k.reset()
    w, x, y, z = k.states["vehicle-0"].quat_wxyz
    run_episode(base_config.override({"mission.max_ticks": 3}), 3, record=path)
    for chunk in RrdReader(str(path)).stream().to_chunks():
        if str(chunk.entity_path) == "/world/vehicle/0":
            batch = chunk.to_record_batch()
            col = next(n for n in batch.schema.names if n.endswith("quaternion"))
            q0 = batch.column(col).to_pylist()[0][0]
            assert q0 == [float(v) for v in (x, y, z, w)] or all(
                abs(a - b) < 1e-6 for a, b in zip(q0, (x, y, z, w), strict=True)
            )
            break
    else:
        raise AssertionError("no vehicle transform recorded")


def _by_entity(path) -> dict[str, list]:
    from rerun.chunk import RrdReader

    out: dict[str, list] = {}
    for chunk in RrdReader(str(path)).stream().to_chunks():
        out.setdefault(str(chunk.entity_path), []).append(chunk.to_record_batch())
    return out


def _column(batches, name: str) -> list:
    return [v for b in batches for v in b.column(name).to_pylist()]


def test_each_vehicle_has_its_own_box_trail_and_colour_and_the_recording_a_name(
    base_config, rerun_home, tmp_path
):
    from mjtestbed.recording.recorder import HULL_HALF_SIZES_M, TRAIL_LIFT_M, vehicle_color

    path = tmp_path / "fleet.rrd"
    cfg = base_config.override({"entities": 3, "mission.max_ticks": 40})
    run_episode(cfg, 3, record=path)
    chunks = _by_entity(path)
    assert _column(chunks["/__properties"], "RecordingInfo:name") == [["supply-run, seed 3"]]
    manifests = [json.loads(t) for t in read_manifests(path)]
    packed = set()
    for i in range(3):
        # the box: the hull's real size, solid, in the vehicle's colour, under its pose
        hull = chunks[f"/world/vehicle/{i}/hull"]
        assert _column(hull, "Boxes3D:half_sizes")[0][0] == pytest.approx(HULL_HALF_SIZES_M)
        assert _column(hull, "Boxes3D:fill_mode") == [[3]]  # solid
        r, g, b = vehicle_color(i)
        assert _column(hull, "Boxes3D:colors")[0][0] == (r << 24) | (g << 16) | (b << 8) | 255
        packed.add(_column(hull, "Boxes3D:colors")[0][0])
        # the trail: one segment a tick from the last position to this one, chained end to
        # start, along the positions the manifests report for this vehicle
        strips = [s[0] for s in _column(chunks[f"/world/trail/{i}"], "LineStrips3D:strips")]
        assert len(strips) >= 10
        for a, b in itertools.pairwise(strips):
            assert a[1] == b[0]
        seen = [
            next(e["position_m"] for e in m["entities"] if e["id"] == f"vehicle-{i}")
            for m in manifests
        ]
        ends = np.array([s[1] for s in strips]) - [0.0, 0.0, TRAIL_LIFT_M]
        dist = np.linalg.norm(ends[:, None, :] - np.array(seen)[None, :, :], axis=2).min(axis=1)
        assert dist.max() < 0.01, dist.max()
        assert set(_column(chunks[f"/world/trail/{i}"], "LineStrips3D:colors")[0]) <= packed
    assert len(packed) == 3  # three vehicles, three colours
    assert "/world/convoy" not in chunks and "/world/vehicle/0/trajectory" not in chunks


def test_a_rendezvous_recording_shows_the_depots_stocks_and_the_threats(rerun_home, tmp_path):
    from mjtestbed.kernel.config import load_config

    root = Path(__file__).resolve().parents[2]
    cfg = load_config(root / "experiments" / "rendezvous_default.toml")
    path = tmp_path / "rv.rrd"
    s = run_episode(cfg.override({"mission.max_ticks": 200}), 3, record=path)
    chunks = _by_entity(path)
    depot = _column(chunks["/world/supply_depot/depot-a"], "Points3D:labels")
    assert depot[0] == ["depot-a"]
    assert _column(chunks["/world/threat/t1"], "Points3D:positions")[0][0][:2] == [80.0, 80.0]
    stock = [v[0] for v in _column(chunks["/supply/depot-a/stock_pct"], "Scalars:scalars")]
    assert len(stock) == s.ticks and stock[-1] == pytest.approx(s.depots["depot-a"] / 10.0)
    # the tanker's route, from its depot; each unit's time under a threat's eye; what it sees
    (route,) = _column(chunks["/world/supply_route/tanker-1"], "LineStrips3D:strips")[0]
    depot_xy = _column(chunks["/world/supply_depot/depot-a"], "Points3D:positions")[0][0][:2]
    assert math.dist(route[0][:2], depot_xy) < cfg.resupply.radius_m
    for v in s.vehicles:
        seen = [x[0] for x in _column(chunks[f"/supply/{v.id}/exposure_s"], "Scalars:scalars")]
        assert len(seen) == s.ticks and seen == sorted(seen) and seen[-1] == v.exposure_s
    assert max(v.exposure_s for v in s.vehicles) > 0
    image = next(b for b in chunks["/map/exposure"] if "SegmentationImage:buffer" in b.schema.names)
    (fmt,) = image.column("SegmentationImage:format").to_pylist()[0]
    (seen,) = image.column("SegmentationImage:buffer").to_pylist()[0]
    assert (fmt["height"], fmt["width"]) == (161, 161) and 0 < sum(seen) < len(seen)
