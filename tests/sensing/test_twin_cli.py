"""``mjtestbed twin`` as a user runs it: real subprocesses, files and exit codes."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from PIL import Image
from sensing_twin_helpers import episode, wall_heightmap

from mjtestbed.terrain.io import write_heightmap

ENV = {**os.environ, "MUJOCO_GL": "disable"}


def twin(*args: str, env=None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "mjtestbed", "twin", *args],
        capture_output=True,
        text=True,
        timeout=180,
        env=env or ENV,
    )


def test_jsonl_with_a_heightmap_file_writes_frames_and_reports_invalid(tmp_path):
    hmf = tmp_path / "wall.npy"
    write_heightmap(wall_heightmap(), hmf)
    lines = [m.to_json() for m in episode(6)]
    lines.insert(3, lines[3].replace('"fuel_pct":69.0', '"fuel_pct":-3.0'))
    src = tmp_path / "ep.jsonl"
    src.write_text("\n".join(lines) + "\n")
    out = tmp_path / "frames"
    r = twin(
        str(src),
        "--out",
        str(out),
        "--heightmap",
        str(hmf),
        "--every",
        "2",
        "--json",
        "--max-px",
        "200",
    )
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    assert rep["valid"] == 6 and rep["invalid"] == 1 and rep["frames"] == 4  # 0, 2, 4, last
    assert rep["invalid_by_reason"] == {"schema_invalid": 1}
    assert "fuel_pct" in rep["invalid_examples"][0]["message"]
    frames = sorted(out.glob("frame_*.png"))
    assert len(frames) == 4
    with Image.open(frames[0]) as im:
        assert im.size[0] == 200
    # --strict turns an invalid manifest into a failing exit code
    r = twin(str(src), "--out", str(out), "--heightmap", str(hmf), "--strict")
    assert r.returncode == 1 and "invalid by reason" in r.stdout


def test_config_run_renders_an_episode(tmp_path):
    out = tmp_path / "frames"
    cfg = tmp_path / "run.toml"
    cfg.write_text(
        'backend = "kinematic"\nentities = 3\n[terrain]\npreset = "rolling"\nsize = 81\n'
        "[mission]\nmin_distance_m = 30.0\nmax_ticks = 30\n"
    )
    r = twin("--config", str(cfg), "--out", str(out), "--every", "10", "--gif", "--json")
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    assert rep["invalid"] == 0 and rep["valid"] >= 2 and rep["gif"]
    assert len(list(out.glob("frame_*.png"))) == rep["frames"] >= 1
    assert (out / "twin.gif").is_file() and (out / "twin_report.json").is_file()


def test_bad_usage_is_one_clear_error(tmp_path):
    r = twin("--out", str(tmp_path))
    assert r.returncode == 2 and "exactly one of" in " ".join(r.stderr.split())
    r = twin(str(tmp_path / "missing.rrd"), "--out", str(tmp_path))
    assert r.returncode == 2 and "does not exist" in " ".join(r.stderr.split())
    bad = tmp_path / "bad.jsonl"
    bad.write_text("{}\n")
    r = twin(str(bad), "--out", str(tmp_path / "f"))
    assert r.returncode == 1 and "no valid manifest" in " ".join(r.stderr.split())


def test_listen_renders_a_live_stream(tmp_path):
    import re
    import socket

    out = tmp_path / "live"
    args = ["--listen", "0", "--out", str(out), "--idle-timeout", "1.0", "--duration", "60"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "mjtestbed", "twin", *args, "--json", "--max-px", "128"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=ENV,
    )
    try:
        line = proc.stderr.readline()
        port = int(re.search(r"udp://[\d.]+:(\d+)", line).group(1))
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            for m in episode(4):
                sock.sendto(m.to_json_bytes(), ("127.0.0.1", port))
            sock.sendto(b"not json", ("127.0.0.1", port))
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 0, stderr
    rep = json.loads(stdout)
    assert rep["valid"] == 4 and rep["frames"] == 4
    assert rep["invalid_by_reason"] == {"malformed_json": 1}
    assert len(list(out.glob("frame_*.png"))) == 4


def test_preset_larger_than_max_px_renders(tmp_path):
    # high_relief is 1000 x 1000 posts, more than the default 768 px: this used to crash with
    # "ValueError: box offset can't be negative"
    src = tmp_path / "ep.jsonl"
    src.write_text("\n".join(m.to_json() for m in episode(2)) + "\n")
    out = tmp_path / "frames"
    r = twin(str(src), "--preset", "high_relief", "--out", str(out), "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["frames"] == 2
    with Image.open(sorted(out.glob("frame_*.png"))[0]) as im:
        assert im.size[0] == 768
