"""``mjtestbed experiment``: real subprocesses, real files, Ctrl-C and --resume."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mjtestbed.experiments.episodes import supply_run

EXE = [sys.executable, "-m", "mjtestbed"]
ENV = {**os.environ, "MUJOCO_GL": "disable"}


def _run(*args: str, timeout: float = 240) -> subprocess.CompletedProcess:
    return subprocess.run(
        [*EXE, *args], capture_output=True, text=True, env=ENV, timeout=timeout, check=False
    )


def test_experiment_a_json(tmp_path):
    cfg = tmp_path / "a.toml"
    cfg.write_text(
        "runs = 300\nslope_max_deg = 30.0\nextra_slope_max_deg = [45.0]\n"
        '[terrain]\npreset = "small_test"\nseed = 3\n'
        "[physics]\nn = 2\ncell_size_m = 0.5\nhold_s = 1.0\ndrive_s = 2.0\n"
    )
    out = tmp_path / "out"
    proc = _run(
        "experiment",
        "a",
        "--config",
        str(cfg),
        "--json",
        "--workers",
        "2",
        "--out",
        str(out),
        "--no-progress",
    )
    assert proc.returncode == 0, proc.stderr
    res = json.loads(proc.stdout)
    for method in ("random", "terrain_aware"):
        assert set(res[method]) == {"n", "invalid", "failure_rate"}
        assert res[method]["n"] == 300
    assert res["terrain_aware"]["invalid"] == 0
    assert res["random"]["failure_rate"] == res["random"]["invalid"] / 300
    assert 0.0 < res["traversable_fraction"] < 1.0
    # the paired 45° judgement of the same random spawns fails less often
    assert res["levels"][1]["random"]["failure_rate"] <= res["random"]["failure_rate"]
    phys = res["physics"]
    assert phys["backend"] == "mujoco"
    assert phys["random"]["n"] == phys["terrain_aware"]["n"] == 2
    for name in ("fig1_validity.png", "fig2_spawn_map.png", "tables.md", "validity.csv"):
        assert (out / name).stat().st_size > 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["seed"] == res["seed"]
    assert manifest["config"]["terrain"]["preset"] == "small_test"
    assert "experiment a" in manifest["command"]
    assert manifest["versions"]["mujoco"]


# Experiment B on a 61 x 61 map with short routes: an episode costs ~40 ms of kinematic work
# (the shipped map's cost ~220 ms), and 60 of them leave a window for Ctrl-C mid-run.
SMALL_B = """seed = 2026
runs = 30
sut = "greedy"
physics = "kinematic"
paired = true
[[conditions]]
name = "permissive"
interdiction_rate = 0.0
[[conditions]]
name = "contested"
interdiction_rate = 0.4
[episode.terrain]
size = 61
[episode.terrain.procedural]
size = 61
[episode.mission]
min_distance_m = 30.0
max_ticks = 300
"""
SMALL_B_EPISODES = 60


def _ctrl_c_reaches_the_child() -> None:
    """In the child, before exec: SIGINT handled by default and not blocked. A child inherits an
    ignored SIGINT (a background shell's jobs) and a blocked one (the calling thread's mask);
    in the full suite the run once finished with exit 0 after the Ctrl-C below."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def test_ctrl_c_keeps_finished_episodes_and_resume_finishes(tmp_path):
    out = tmp_path / "b"
    cfg = tmp_path / "b.toml"
    cfg.write_text(SMALL_B)
    args = [
        "experiment",
        "b",
        "--config",
        str(cfg),
        "--workers",
        "2",
        "--out",
        str(out),
        "--no-progress",
    ]
    proc = subprocess.Popen(
        [*EXE, *args], env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=_ctrl_c_reaches_the_child,
    )  # fmt: skip
    store = out / "episodes.jsonl"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if store.is_file() and store.read_text().count("\n") >= 2:
            break
        time.sleep(0.05)
    if proc.poll() is not None:
        pytest.fail(f"the run ended before it could be interrupted: {proc.communicate()}")
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "--resume" in err
    saved = store.read_bytes()
    assert saved.endswith(b"\n")
    kept = [json.loads(line) for line in saved.splitlines()]
    assert 2 <= len(kept) < SMALL_B_EPISODES

    done = _run(*args, "--resume", "--json")
    assert done.returncode == 0, done.stderr
    assert store.read_bytes().startswith(saved)  # nothing finished was lost or re-run
    records = [json.loads(line) for line in store.read_text().splitlines()]
    assert len({r["key"] for r in records}) == len(records) == SMALL_B_EPISODES
    res = json.loads(done.stdout)
    for cond in ("permissive", "contested"):
        c = res[cond]
        assert c["runs"] == SMALL_B_EPISODES // 2
        for key in ("completion_rate", "starvations", "mttf_ticks", "mean_fuel_on_arrival"):
            assert key in c
        assert set(c["service"]) == {"success", "denial", "latency"}
    assert res["permissive"]["service"]["denial"] == 0
    # a saved record equals a fresh run of the same task
    rec = kept[0]
    assert supply_run(rec["params"], rec["seed"]) == rec["result"]


def test_experiment_sensitivity_small(tmp_path):
    cfg = tmp_path / "s.toml"
    cfg.write_text(
        "runs = 2\nslope_max_deg = [20.0, 30.0, 40.0]\nkey_percentile = [80.0, 95.0]\n"
        "spawn_probe_n = 200\ninterdiction_rate = [0.0, 0.6]\n"
        'suts = ["greedy", "risk_aware"]\nphysics = "kinematic"\n'
        '[terrain]\npreset = "small_test"\nseed = 3\n'
    )
    out = tmp_path / "s"
    proc = _run(
        "experiment",
        "sensitivity",
        "--config",
        str(cfg),
        "--json",
        "--workers",
        "2",
        "--out",
        str(out),
        "--no-progress",
    )
    assert proc.returncode == 0, proc.stderr
    res = json.loads(proc.stdout)
    cfree = [r["traversable_fraction"] for r in res["slope_sweep"]]
    assert cfree == sorted(cfree) and cfree[0] < cfree[-1]
    key = [r["key_fraction"] for r in res["key_sweep"]]
    assert key[0] > key[1]
    assert set(res["interdiction_sweep"]) == {"greedy", "risk_aware"}
    assert [r["runs"] for r in res["interdiction_sweep"]["greedy"]] == [2, 2]
    assert (out / "fig_sensitivity.png").stat().st_size > 0
    assert "| 60% |" in (out / "tables.md").read_text()


def test_bad_flags_are_one_line_errors(tmp_path):
    proc = _run("experiment", "b", "--backend", "dask", "--out", str(tmp_path))
    assert proc.returncode == 2
    assert "--backend='dask' is not one of local, ray" in " ".join(proc.stderr.split())
    proc = _run("experiment", "a", "--config", str(Path(tmp_path) / "missing.toml"))
    assert proc.returncode == 2
    assert "does not exist" in " ".join(proc.stderr.split())
