"""The 2-D twin: frames, what the SUT sees, ICD validation, .rrd/JSONL/UDP sources."""

from __future__ import annotations

import itertools
import json
import math
import socket
import threading

import numpy as np
import pytest
from PIL import Image
from sensing_twin_helpers import episode, manifest, walled_terrain

from mjtestbed.sensing import SensorParams
from mjtestbed.twin import (
    TwinRenderer,
    TwinSession,
    manifests_from_jsonl,
    manifests_from_rrd,
    render_texts,
    run_udp,
    terrain_from_rrd,
    write_rrd_manifests,
)


@pytest.fixture(scope="module")
def walled():
    return walled_terrain()


def test_sut_sees_only_what_the_terrain_allows(walled):
    r = TwinRenderer(walled, sensor=SensorParams(sensor_height_m=2.0, target_height_m=1.0))
    sut, seen = r.sees(manifest(0, (10.0, 30.0), {"near": (20.0, 45.0), "behind": (55.0, 30.0)}))
    assert sut.id == "vehicle-0"
    assert seen == {"near": True, "behind": False}
    # fog: visibility 8 m hides the near one too
    _, seen = r.sees(
        manifest(0, (10.0, 30.0), {"near": (20.0, 45.0), "behind": (55.0, 30.0)}, visibility_m=8)
    )
    assert seen == {"near": False, "behind": False}


def test_frames_have_the_expected_size_and_change_as_the_episode_moves(walled, tmp_path):
    renderer = TwinRenderer(walled, max_px=256)
    session = TwinSession(renderer, tmp_path, every=3, gif=True)
    for m in episode(12):
        session.feed_text(m.to_json())
    report = session.finish()
    assert report.valid == 12 and report.invalid_total == 0
    # every 3rd manifest, and the last one (the end state)
    assert len(report.frames) == 5 and report.frame_ticks == [0, 3, 6, 9, 11]
    w, h = renderer.frame_size
    assert w == 256 and h > 256
    imgs = []
    for p in report.frames:
        with Image.open(p) as im:
            imgs.append(np.asarray(im.convert("RGB")))
    assert all(im.shape == (h, w, 3) for im in imgs)
    for a, b in itertools.pairwise(imgs):
        assert (a != b).any(axis=2).mean() > 0.001  # the SUT moved: the frame changed
    # the header changes colour with the threat level (LOW green -> HIGH red)
    assert imgs[0][10, 20, 1] > imgs[0][10, 20, 0]
    assert imgs[-1][10, 20, 0] > imgs[-1][10, 20, 1]
    # the viewshed shades the terrain hidden behind the wall: east of it is darker early on
    _, y_px = renderer.to_px(0.0, 30.0)
    x_open, _ = renderer.to_px(30.0, 30.0)
    x_hidden, _ = renderer.to_px(50.0, 30.0)
    first = imgs[0].astype(int)
    assert first[int(y_px) + 4, int(x_hidden)].sum() < first[int(y_px) + 4, int(x_open)].sum()
    assert report.gif is not None
    with Image.open(report.gif) as gif:
        assert gif.n_frames == 5
    saved = json.loads((tmp_path / "twin_report.json").read_text())
    assert saved["frames"] == 5 and saved["invalid"] == 0


def test_invalid_manifest_is_reported_not_drawn(walled, tmp_path):
    good = [m.to_json() for m in episode(4)]
    bad_fuel = good[1].replace('"fuel_pct":83.0', '"fuel_pct":-3.0')
    assert bad_fuel != good[1]
    lines = [good[0], bad_fuel, "{not json", good[2], good[3].replace('"1.1"', '"9.9"', 1)]
    path = tmp_path / "episode.jsonl"
    path.write_text("\n".join(lines) + "\n")
    report = render_texts(manifests_from_jsonl(path), tmp_path / "frames", walled)
    assert report.received == 5 and report.valid == 2 and report.invalid_total == 3
    assert dict(report.invalid_counts) == {"schema_invalid": 1, "malformed_json": 1, "version": 1}
    fuel = next(i for i in report.invalid if i.reason == "schema_invalid")
    assert fuel.index == 1 and "fuel_pct" in fuel.message
    # only the valid manifests became frames (ticks 0 and 2), and the trail skips tick 1
    assert report.frame_ticks == [0, 2]
    assert len(list((tmp_path / "frames").glob("frame_*.png"))) == 2


def test_rrd_with_the_recorder_layout_round_trips(walled, tmp_path, monkeypatch):
    for var in ("XDG_CONFIG_HOME", "XDG_DATA_HOME", "XDG_CACHE_HOME"):
        monkeypatch.setenv(var, str(tmp_path / var.lower()))
    texts = [m.to_json() for m in episode(6)]
    path = write_rrd_manifests(tmp_path / "ep.rrd", [(k, t) for k, t in enumerate(texts)][::-1])
    back = manifests_from_rrd(path)
    assert back == texts  # tick order, whatever the logging order
    report = render_texts(back, tmp_path / "frames", walled, every=2)
    assert report.valid == 6 and report.frame_ticks == [0, 2, 4, 5]


def test_recorded_kernel_episode_gives_its_terrain_and_frames(tmp_path, monkeypatch):
    from mjtestbed.kernel import load_config, run_episode
    from mjtestbed.kernel.scenario import build_scenario

    for var in ("XDG_CONFIG_HOME", "XDG_DATA_HOME", "XDG_CACHE_HOME"):
        monkeypatch.setenv(var, str(tmp_path / var.lower()))
    cfg = load_config(None).override(
        {
            "backend": "kinematic",
            "mission.max_ticks": 40,
            "terrain.size": 81,
            "mission.min_distance_m": 30.0,
            "entities": 3,
        }
    )
    rrd = tmp_path / "ep.rrd"
    run_episode(cfg, 3, record=rrd)
    texts = manifests_from_rrd(rrd)
    assert len(texts) >= 2
    terrain = terrain_from_rrd(rrd)
    sc = build_scenario(cfg, 3)
    np.testing.assert_array_equal(terrain.heightmap.elevation_m, sc.heightmap.elevation_m)
    assert terrain.heightmap.origin_m == sc.heightmap.origin_m
    np.testing.assert_array_equal(terrain.classes, sc.analysis.classes)
    report = render_texts(texts, tmp_path / "frames", terrain, every=10, max_px=200)
    n = len(texts)
    assert report.invalid_total == 0
    assert len(report.frames) == math.ceil(n / 10) + (1 if (n - 1) % 10 else 0)


def test_live_udp_stream_counts_invalid_datagrams(walled, tmp_path):
    renderer = TwinRenderer(walled, max_px=128)
    session = TwinSession(renderer, tmp_path)
    ready = threading.Event()
    addr: list[tuple[str, int]] = []
    result = {}

    def on_ready(a):
        addr.append(a)
        ready.set()

    def run():
        result["report"] = run_udp(
            session, port=0, idle_timeout_s=0.5, duration_s=20.0, on_ready=on_ready
        )

    th = threading.Thread(target=run)
    th.start()
    assert ready.wait(10.0)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for i, m in enumerate(episode(5)):
            sock.sendto(m.to_json_bytes(), addr[0])
            if i == 2:
                sock.sendto(b'{"schema_version": "1.0", "tick": "x"}', addr[0])
                sock.sendto(b"\xff\xfe", addr[0])
    finally:
        sock.close()
    th.join(30.0)
    report = result["report"]
    assert report.valid == 5 and len(report.frames) == 5
    assert report.invalid_total == 2 and report.received == 7
    assert set(report.invalid_counts) == {"schema_invalid", "non_utf8"}


def test_no_terrain_draws_on_world_bounds(tmp_path):
    renderer = TwinRenderer(None, max_px=160)
    report = TwinSession(renderer, tmp_path).consume(m.to_json() for m in episode(3))
    assert len(report.frames) == 3
    with Image.open(report.frames[0]) as im:
        assert im.size == renderer.frame_size


def test_rrd_without_a_usable_config_falls_back_to_the_logged_elevation(tmp_path, monkeypatch):
    import rerun as rr

    for var in ("XDG_CONFIG_HOME", "XDG_DATA_HOME", "XDG_CACHE_HOME"):
        monkeypatch.setenv(var, str(tmp_path / var.lower()))
    hm = walled_terrain().heightmap
    path = tmp_path / "old.rrd"
    rec = rr.RecordingStream("mjtestbed", recording_id="old", send_properties=False)
    rec.save(str(path))
    rec.log("episode/config", rr.TextDocument('{"no_such_field": 1}'), static=True)
    rec.log("episode/seed", rr.TextDocument('{"seed": 0}'), static=True)
    rec.log("map/elevation", rr.DepthImage(hm.elevation_m, meter=1.0), static=True)
    for k, m in enumerate(episode(3)):
        rec.set_time("tick", sequence=k)
        rec.log("world/manifest", rr.TextDocument(m.to_json(), media_type="application/json"))
    rec.flush()
    rec.disconnect()
    terrain = terrain_from_rrd(path)
    np.testing.assert_array_equal(terrain.heightmap.elevation_m, hm.elevation_m)
    assert terrain.heightmap.extent_m == hm.extent_m  # placed on the manifests' world_bounds
    assert terrain.classes is not None and terrain.classes.shape == hm.shape


@pytest.mark.parametrize(("cols", "width"), [(1000, 768), (2000, 100), (769, 768), (40, 300)])
def test_background_resampling_keeps_the_post_to_pixel_mapping(cols, width):
    # more posts than pixels used to put PIL's source box at a negative offset (ValueError);
    # a linear ramp must land on to_px's mapping: post c at pixel c (width - 1) / (cols - 1)
    from mjtestbed.twin.rendering import _resample_rgb

    ramp = np.arange(cols) * 200.0 / (cols - 1)
    rgb = np.rint(np.broadcast_to(ramp[None, :, None], (7, cols, 3))).astype(np.uint8)
    img = np.asarray(_resample_rgb(rgb, width, 64))
    assert img.shape == (64, width, 3)
    expected = np.arange(width) * 200.0 / (width - 1)
    assert np.abs(img[32, :, 0] - expected).max() < 1.5


def test_a_map_with_more_posts_than_pixels_renders(tmp_path):
    from mjtestbed.terrain.heightmap import Heightmap
    from mjtestbed.twin import TwinTerrain

    rng = np.random.default_rng(0)
    z = np.cumsum(rng.normal(size=(1000, 1000)), axis=1).astype(np.float32)
    terrain = TwinTerrain.from_heightmap(Heightmap.from_array(z, 1.0))
    renderer = TwinRenderer(terrain, max_px=768)
    assert renderer.frame_size[0] == 768
    m = manifest(0, (10.0, 30.0), {"near": (20.0, 45.0)})
    frame = np.asarray(renderer.render(m))
    assert frame.shape == (renderer.frame_size[1], 768, 3)
    assert frame[60:-30].std() > 5  # the terrain is drawn, not a flat fill
