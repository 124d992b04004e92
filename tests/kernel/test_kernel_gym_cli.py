"""The Gymnasium env and the episode / replay commands (real subprocesses)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from kernel_expected import EPISODE_SUMMARY_KEYS

import mjtestbed.envs  # noqa: F401 - registers the env

MJT = [sys.executable, "-m", "mjtestbed"]


def test_supply_run_env_passes_the_gymnasium_checker():
    env = gym.make("mjtestbed/SupplyRun-v0")
    check_env(env.unwrapped)
    obs, _ = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    assert obs[4] == 1.0  # full tank
    for _ in range(20):
        obs, _reward, *_ = env.step(np.array([1.0, 1.0, -1.0], np.float32))
        assert env.observation_space.contains(obs)
    assert obs[3] > 0.5  # driving at more than half speed
    assert obs[4] < 1.0  # and burning fuel
    env.close()


def test_env_reset_is_seeded():
    env = gym.make("mjtestbed/SupplyRun-v0")
    a, ia = env.reset(seed=9)
    b, ib = env.reset(seed=9)
    c, _ = env.reset(seed=10)
    assert np.array_equal(a, b) and ia == ib
    assert not np.array_equal(a, c)
    env.close()


def test_episode_run_json_summary(tmp_path):
    env = dict(os.environ, XDG_CONFIG_HOME=str(tmp_path), XDG_DATA_HOME=str(tmp_path))
    rrd = tmp_path / "ep.rrd"
    out = subprocess.run(
        [*MJT, "episode", "run", "--backend=kinematic", "--seed=2", "--json", f"--record={rrd}"],
        capture_output=True,
        text=True,
        check=True,
        env=env,
        timeout=120,
    ).stdout
    summary = json.loads(out)
    assert tuple(summary)[: len(EPISODE_SUMMARY_KEYS)] == EPISODE_SUMMARY_KEYS
    assert summary["outcome"] in ("COMPLETED", "STARVED", "IMMOBILIZED", "TIMEOUT")
    assert summary["seed"] == 2 and summary["backend"] == "kinematic"
    check = subprocess.run(
        [*MJT, "replay", "--check", str(rrd)], capture_output=True, text=True, env=env, timeout=120
    )
    assert check.returncode == 0, check.stderr
    assert f"{summary['ticks'] + 1} manifests" in check.stderr


def test_episode_run_bad_input_is_one_clear_line(tmp_path):
    bad = subprocess.run(
        [*MJT, "episode", "run", "--set", "logistics.r_base=-1", "--physics", "kinematic"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert bad.returncode == 2
    assert "r_base" in " ".join(bad.stderr.split())
    missing = subprocess.run(
        [*MJT, "replay", "--check", str(tmp_path / "nope.rrd")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert missing.returncode == 2
    assert "does not exist" in " ".join(missing.stderr.split())  # rich may wrap the line


def test_reset_passes_over_an_episode_seed_whose_map_has_no_start_and_goal(monkeypatch):
    from gymnasium.utils import seeding

    from mjtestbed.envs.supply_run import RESET_DRAWS, SupplyRunEnv
    from mjtestbed.errors import SamplingError
    from mjtestbed.kernel.kernel import EnvironmentLogicKernel

    env = SupplyRunEnv(overrides={"mission.min_distance_m": 200.0})  # ~1 map in 10 has no pair
    for reset_seed in range(60):
        first = int(seeding.np_random(reset_seed)[0].integers(0, 2**31 - 1))
        try:
            EnvironmentLogicKernel(env.config, first)
        except SamplingError:
            break
    else:
        pytest.fail("no reset seed in 0..59 draws a map without a start and goal first")
    obs, info = env.reset(seed=reset_seed)
    assert info["episode_seed"] != first and env.observation_space.contains(obs)
    again, info_again = env.reset(seed=reset_seed)
    assert info_again == info and np.array_equal(again, obs)  # still reproducible
    env.close()
    from mjtestbed.envs import supply_run

    tried = []

    def counted(config, seed, **kw):
        tried.append(seed)
        return EnvironmentLogicKernel(config, seed, **kw)

    hopeless = SupplyRunEnv(overrides={"mission.min_distance_m": 5000.0})
    monkeypatch.setattr(supply_run, "EnvironmentLogicKernel", counted)
    with pytest.raises(SamplingError):
        hopeless.reset(seed=1)  # after RESET_DRAWS maps, the last one's reason
    assert len(tried) == RESET_DRAWS == len(set(tried))  # that many, each a new seed
