"""Live viewing: `sil --rerun web|native`, the recorder's stream, its camera and its layer."""

from __future__ import annotations

import json
import subprocess
import sys
import time
import warnings
from urllib.request import urlopen

import numpy as np

from mjtestbed.kernel import load_config
from mjtestbed.recording.recorder import RecordingScene, default_camera, read_manifests
from mjtestbed.recording.viewer import free_port, grpc_url, rerun_binary
from mjtestbed.sil.session import SilSession
from mjtestbed.transport.udp import ManifestReceiver

SIL = [sys.executable, "-m", "mjtestbed", "sil", "--physics", "kinematic", "--rate", "20"]


def test_sil_session_streams_every_tick_to_a_rerun_viewer(tmp_path, rerun_env):
    # A real rerun process listens for the stream and writes what it receives to a file.
    port = free_port()
    saved = tmp_path / "live.rrd"
    sink = subprocess.Popen(
        [rerun_binary(), "--port", str(port), "--save", str(saved)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=rerun_env,
    )
    listener = ManifestReceiver("127.0.0.1", 0)
    try:
        session = SilSession(
            load_config(None),
            1,
            rate_hz=20.0,
            duration_s=1.5,
            physics="kinematic",
            telemetry_port=0,
            command_port=0,
            manifest_to=[f"127.0.0.1:{listener.address[1]}"],
            rerun_url=grpc_url("127.0.0.1", port),
        )
        stats = session.run()
        time.sleep(1.0)  # the sink writes what it has received
    finally:
        sink.terminate()
        sink.wait(timeout=30)
        listener.close()
    assert stats.ticks == 30
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a stream saved by a stopped viewer has no footer
        texts = read_manifests(saved)
    ticks = [json.loads(t)["tick"] for t in texts]
    assert ticks == list(range(stats.ticks + 1))  # the spawn manifest and every tick, in order


def test_sil_rerun_web_serves_the_viewer_while_the_session_runs(tmp_path, rerun_env):
    listener = ManifestReceiver("127.0.0.1", 0)
    cmd = [*SIL, "--duration", "3", "--rerun", "web", "--json", "--telemetry-port", "0"]
    cmd += ["--command-port", "0", "--manifest-to", f"127.0.0.1:{listener.address[1]}"]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=rerun_env
    )
    try:
        lines = [proc.stderr.readline()]
        while not lines[-1].startswith("web viewer: ") and lines[-1] and len(lines) < 50:
            lines.append(proc.stderr.readline())  # rerun's own warnings may come first
        assert lines[-1].startswith("web viewer: http://"), lines
        url = lines[-1].split(": ", 1)[1].strip()
        with urlopen(url, timeout=30) as r:  # served during the session
            assert "re_viewer" in r.read().decode()
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        listener.close()
    assert proc.returncode == 0, err
    stats = json.loads(out)  # stdout holds the statistics alone
    assert stats["ticks"] == 60
    try:
        urlopen(url, timeout=5)
        raise AssertionError("the web viewer outlived the session")
    except OSError:
        pass


def test_sil_rerun_refuses_a_bad_value_and_native_without_a_display(rerun_env):
    bad = subprocess.run(
        [*SIL, "--duration", "1", "--rerun", "browser"],
        capture_output=True,
        text=True,
        env=rerun_env,
        timeout=120,
    )
    assert bad.returncode == 2 and "--rerun browser: must be native or web" in bad.stderr
    native = subprocess.run(
        [*SIL, "--duration", "1", "--rerun", "native"],
        capture_output=True,
        text=True,
        env=rerun_env,  # no DISPLAY
        timeout=120,
    )
    err = " ".join(native.stderr.split())
    assert native.returncode == 2, native.stderr
    assert "needs a display" in err and "--rerun web" in err and "Traceback" not in err


def _scene(start_xy: tuple[float, float]) -> RecordingScene:
    rows, cols = 101, 201  # 200 m east-west, 100 m north-south, a 40 m ridge along x
    elevation = np.tile(40.0 * np.sin(np.linspace(0, np.pi, cols)), (rows, 1))
    sx, sy = start_xy
    return RecordingScene(
        scenario_id="s",
        config_hash="h",
        seed=0,
        config_json="{}",
        seed_json="{}",
        dt_s=0.1,
        elevation_m=elevation,
        classes=np.zeros((rows, cols), np.uint8),
        origin_m=(1000.0, -50.0),
        cell_size_m=(1.0, 1.0),
        start_xyz=(sx, sy, 1.0),
        goal_xyz=(1100.0, 0.0, 41.0),
        goal_radius_m=4.0,
    )


def test_default_camera_frames_the_whole_terrain_with_the_start_in_front():
    for start in [(1010.0, -40.0), (1190.0, 45.0), (1100.0, 0.0)]:
        scene = _scene(start)
        eye, target = default_camera(scene)
        x0, y0, x1, y1 = scene.extent_m
        assert np.allclose(target[:2], [(x0 + x1) / 2, (y0 + y1) / 2])  # looks at the middle
        assert eye[2] > scene.elevation_m.max()  # from above the terrain
        forward = (target - eye) / np.linalg.norm(target - eye)
        corners = [
            (x, y, z) for x in (x0, x1) for y in (y0, y1) for z in (0.0, scene.elevation_m.max())
        ]
        for p in [*corners, scene.start_xyz]:
            ray = np.asarray(p) - eye
            angle = np.degrees(np.arccos(ray @ forward / np.linalg.norm(ray)))
            assert angle < 25.0, (start, p, angle)  # inside a 50° field of view, with margin
        start = np.asarray(scene.start_xyz)
        if np.linalg.norm(start[:2] - target[:2]) > 1.0:
            # the start is on the camera's side of the map, not behind the terrain
            assert np.linalg.norm(start - eye) < np.linalg.norm(target - eye)


def test_the_recorder_does_not_import_the_kernel():
    code = (
        "import sys, mjtestbed.recording.recorder; "
        "print(sorted(m for m in sys.modules if m.startswith('mjtestbed.kernel')))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    assert out.stdout.strip() == "[]", out.stdout
