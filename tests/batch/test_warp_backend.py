"""Batch size 1 on MuJoCo Warp against the CPU MuJoCo backend, and the errors users meet."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mjtestbed.errors import ConfigError, PhysicsError
from mjtestbed.kernel import run_episode
from mjtestbed.kernel.config import load_config
from mjtestbed.kernel.worlds import Worlds
from mjtestbed.physics.warp import WarpWorld
from mjtestbed.physics.warp_device import import_warp, resolve_device

SEED = 3
TICKS = 30


@pytest.fixture(scope="module")
def cfg():
    return load_config(None).override({"mission.max_ticks": TICKS})


@pytest.fixture(scope="module")
def cpu_run(cfg):
    positions = []
    summary = run_episode(
        cfg, SEED, backend="mujoco", on_tick=lambda r: positions.append(r.states["vehicle-0"])
    )
    return summary.to_dict(), positions[-1]


def test_batch_of_one_agrees_with_the_cpu_mujoco_backend(cfg, cpu_run):
    cpu, last = cpu_run
    batch = Worlds(cfg, [SEED], physics="warp", device="cpu")
    warp = batch.run()[0].to_dict()
    assert warp["backend"] == "warp" and cpu["backend"] == "mujoco"
    assert warp["outcome"] == cpu["outcome"] == "TIMEOUT"
    assert warp["ticks"] == cpu["ticks"] == TICKS
    # Same start, same planner, same vehicle: within centimetres after 3 s of driving.
    here = batch.worlds[0].states["vehicle-0"].position_m
    assert np.hypot(here[0] - last.position_m[0], here[1] - last.position_m[1]) < 0.15
    assert warp["distance_m"] == pytest.approx(cpu["distance_m"], rel=0.03)
    assert warp["final_fuel_pct"] == pytest.approx(cpu["final_fuel_pct"], abs=0.2)
    assert warp["burn_total_pct"] == pytest.approx(cpu["burn_total_pct"], rel=0.03)


def test_episode_run_backend_warp_drives_the_serial_kernel(cfg, cpu_run):
    cpu, _ = cpu_run
    os.environ["MJTESTBED_DEVICE"] = "cpu"
    try:
        warp = run_episode(cfg.override({"mission.max_ticks": 10}), SEED, backend="warp")
    finally:
        del os.environ["MJTESTBED_DEVICE"]
    assert warp.backend == "warp" and warp.ticks == 10
    assert warp.start_xy == tuple(cpu["start_xy"])
    assert 0 < warp.distance_m < cpu["distance_m"]


def test_bad_device_names_get_one_clear_line():
    with pytest.raises(ConfigError, match=r"device='tpu' is unknown; choose cpu or cuda"):
        resolve_device("tpu")
    wp, _ = import_warp()
    if wp.is_cuda_available():
        assert resolve_device("cuda") == "cuda"
    else:
        with pytest.raises(ConfigError, match="asks for CUDA but this machine has no CUDA"):
            resolve_device("cuda")
    assert resolve_device("CPU") == "cpu"


def test_the_cli_refuses_a_bad_device_in_one_line(tmp_path: Path):
    exe = Path(sys.executable).with_name("mjtestbed")
    proc = subprocess.run(
        [str(exe), "episode", "run", "--physics", "warp", "--device", "gpu0"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    assert proc.returncode == 2
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert lines[-1] == "error: device='gpu0' is unknown; choose cpu or cuda (cuda:N for GPU N)"
    assert "Traceback" not in proc.stderr
    # Warp's native CUDA-driver warning is not passed on: the one-line note says it
    assert "NVIDIA CUDA driver" not in proc.stderr


def test_only_warps_cuda_driver_line_is_held_back(capfd):
    from mjtestbed.physics.warp_device import _without_cuda_driver_warning

    with _without_cuda_driver_warning():
        os.write(2, b"Warp CUDA warning: Could not find or load the NVIDIA CUDA driver. x\n")
        os.write(2, b"a line of its own\n")
        print("and one from Python", file=sys.stderr)
    err = capfd.readouterr().err
    assert "NVIDIA CUDA driver" not in err
    assert "a line of its own" in err and "and one from Python" in err


def test_a_batch_too_large_for_the_device_is_refused_before_allocating(cfg):
    from mjtestbed.kernel.scenario import build_scenario

    sc = build_scenario(cfg, SEED)
    spawns = np.tile([*sc.start_xy, sc.start_yaw_rad], (2_000_000, 1))
    with pytest.raises(PhysicsError, match=r"nworld=2000000 needs at least .* GB on device 'cpu'"):
        WarpWorld([sc.heightmap], spawns, device="cpu")


def test_warp_experiments_refuse_resume_and_external_suts():
    from mjtestbed.experiments.batch import batch_size_from_env, run_tasks_warp
    from mjtestbed.experiments.runner import Task

    with pytest.raises(ConfigError, match="--resume is not supported with --physics warp"):
        run_tasks_warp([], resume=True)
    task = Task(key="x/0", params={"episode": {}, "sut_link": {}}, seed=1)
    with pytest.raises(ConfigError, match="built-in SUTs only"):
        run_tasks_warp([task])
    os.environ["MJTESTBED_BATCH_SIZE"] = "zero"
    try:
        with pytest.raises(ConfigError, match="MJTESTBED_BATCH_SIZE='zero' must be a whole"):
            batch_size_from_env(4)
    finally:
        del os.environ["MJTESTBED_BATCH_SIZE"]


def test_experiment_b_runs_on_warp_as_one_batch_of_paired_worlds():
    from mjtestbed.experiments.b import run_b
    from mjtestbed.experiments.config import load_experiment_config, parse_experiment_config

    cfg = load_experiment_config("b", None)
    cfg = parse_experiment_config(
        "b",
        {**cfg.model_dump(mode="json"), "runs": 1, "episode": {"mission": {"max_ticks": 5}}},
    )
    os.environ["MJTESTBED_DEVICE"] = "cpu"
    try:
        res = run_b(cfg, physics="warp", progress=False)
    finally:
        del os.environ["MJTESTBED_DEVICE"]
    assert res["physics"] == "warp"
    rows = res["_episodes"]
    assert [r["condition"] for r in rows] == ["permissive", "contested"]
    assert {r["physics"] for r in rows} == {"warp"}
    assert [r["outcome"] for r in rows] == ["TIMEOUT", "TIMEOUT"]
    # Paired: both conditions drive the same map from the same start for 5 ticks.
    assert rows[0]["seed"] == rows[1]["seed"]
    assert rows[0]["distance_m"] == pytest.approx(rows[1]["distance_m"])
