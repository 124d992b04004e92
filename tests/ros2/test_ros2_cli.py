"""``mjtestbed export ros2bag`` as a user runs it: real subprocesses, real files."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest

MJT = [sys.executable, "-m", "mjtestbed"]


def _run(*args, env) -> subprocess.CompletedProcess:
    return subprocess.run(
        [*MJT, "export", "ros2bag", *map(str, args)],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
        check=False,
    )


def _left(folder) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_export_a_recording(episode, rerun_env, tmp_path):
    out = tmp_path / "bag"
    proc = _run(episode.path, "--out", out, "--json", env=rerun_env)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert doc["bag"] == str(out) and doc["vehicles"] == ["vehicle-0", "vehicle-1", "vehicle-2"]
    assert doc["topics"]["/vehicle_0/odom"] == len(episode.manifests) + 1
    assert doc["georeferenced"] is False
    assert sorted(p.name for p in out.iterdir()) == ["bag.mcap", "metadata.yaml"]
    assert _left(tmp_path) == ["bag"]  # no partial folder beside it


def test_export_a_run_folder(episode, geo_episode, rerun_env, tmp_path):
    run = tmp_path / "run"
    (run / "b").mkdir(parents=True)
    shutil.copy(episode.path, run / "a.rrd")
    shutil.copy(geo_episode.path, run / "b" / "geo.rrd")
    proc = _run(run, "--out", tmp_path / "bags", env=rerun_env)
    assert proc.returncode == 0, proc.stderr
    assert "with NavSatFix" in proc.stderr and "no NavSatFix" in proc.stderr
    assert (tmp_path / "bags" / "a" / "metadata.yaml").is_file()
    assert (tmp_path / "bags" / "b" / "geo" / "geo.mcap").is_file()


def _bad(tmp_path, episode):
    not_rrd = tmp_path / "notes.rrd"
    not_rrd.write_text("these are not the episodes you are looking for\n")
    truncated = tmp_path / "cut.rrd"
    data = episode.path.read_bytes()
    truncated.write_bytes(data[: len(data) // 2])
    return {
        "not a recording": (not_rrd, "is not a rerun .rrd file"),
        "truncated": (truncated, "fails `rerun rrd verify`"),
        "missing": (tmp_path / "nothere.rrd", "does not exist"),
    }


@pytest.mark.parametrize("case", ["not a recording", "truncated", "missing"])
def test_bad_input_one_line_exit_2_nothing_left(case, episode, rerun_env, tmp_path):
    src, why = _bad(tmp_path, episode)[case]
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    proc = _run(src, "--out", out_dir / "bag", env=rerun_env)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and why in lines[0], proc.stderr
    assert str(src) in lines[0]
    assert "Traceback" not in proc.stderr
    assert _left(out_dir) == []  # no bag and no hidden partial folder


def test_a_bad_recording_in_a_run_folder_leaves_nothing(episode, rerun_env, tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    shutil.copy(episode.path, run / "good.rrd")
    data = episode.path.read_bytes()
    (run / "zz_cut.rrd").write_bytes(data[: len(data) // 3])
    proc = _run(run, "--out", tmp_path / "bags", env=rerun_env)
    assert proc.returncode == 2 and proc.stderr.startswith("error: ")
    assert "zz_cut.rrd" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert _left(tmp_path) == ["run"]


def test_an_existing_out_is_refused(episode, rerun_env, tmp_path):
    (tmp_path / "bag").mkdir()
    (tmp_path / "bag" / "keep.txt").write_text("mine")
    proc = _run(episode.path, "--out", tmp_path / "bag", env=rerun_env)
    assert proc.returncode == 2 and "exists" in proc.stderr
    assert _left(tmp_path / "bag") == ["keep.txt"]


def test_an_empty_run_folder_is_refused(rerun_env, tmp_path):
    (tmp_path / "run").mkdir()
    proc = _run(tmp_path / "run", "--out", tmp_path / "bags", env=rerun_env)
    assert proc.returncode == 2 and "holds no .rrd recordings" in proc.stderr
