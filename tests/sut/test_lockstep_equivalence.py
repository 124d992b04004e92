"""External SUTs in lockstep give the in-process summaries byte for byte.

The reference clients (Python without mjtestbed, C++) against the built-in ``direct``, and the
``serve`` adapter against the built-in planners on both physics backends.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from sut_helpers import PY_CLIENT, py_cmd

from mjtestbed.kernel import load_config, run_episode
from mjtestbed.sut.remote import SutLink

SEEDS = (1, 2, 5)


def _summaries(config, link=None, seeds=SEEDS):
    return [
        json.dumps(run_episode(config, s, sut_link=link).to_dict(), sort_keys=True) for s in seeds
    ]


def test_python_client_equals_builtin_direct(direct_config):
    link = SutLink(cmd=py_cmd(PY_CLIENT))
    assert _summaries(direct_config, link) == _summaries(direct_config)


def test_cpp_client_equals_builtin_direct(direct_config, cpp_client):
    link = SutLink(cmd=f"{cpp_client} {{endpoint}}")
    remote = _summaries(direct_config, link)
    assert remote == _summaries(direct_config)
    # Waiting asleep instead of spinning changes the timing only, never the results.
    assert _summaries(direct_config, SutLink(cmd=link.cmd, spin_s=0.0)) == remote
    assert {json.loads(r)["outcome"] for r in remote} == {"COMPLETED"}


@pytest.mark.parametrize("sut", ["greedy", "risk_aware"])
def test_served_planner_equals_in_process_kinematic(sut):
    cfg = load_config(None).override({"backend": "kinematic", "sut": sut})
    link = SutLink(cmd=f"{sys.executable} -m mjtestbed.sut.serve {sut} {{endpoint}}")
    remote = _summaries(cfg, link, seeds=(3, 4))
    assert remote == _summaries(cfg, seeds=(3, 4))
    assert all(json.loads(r)["sut"] == sut for r in remote)


@pytest.mark.slow
def test_served_greedy_equals_in_process_mujoco():
    cfg = load_config(None).override({"backend": "mujoco", "sut": "greedy"})
    cfg = cfg.override({"mission.max_ticks": 150})
    link = SutLink(cmd=f"{sys.executable} -m mjtestbed.sut.serve greedy {{endpoint}}")
    assert _summaries(cfg, link, seeds=(1,)) == _summaries(cfg, seeds=(1,))


def test_cli_json_is_byte_identical(cpp_client, tmp_path):
    base = [sys.executable, "-m", "mjtestbed", "episode", "run", "--seed", "7", "--json"]
    base += ["--backend", "kinematic"]
    local = subprocess.run([*base, "--sut", "direct"], capture_output=True, check=True)
    remote = subprocess.run(
        [*base, "--set", "sut=direct", "--sut-cmd", f"{cpp_client} {{endpoint}}"],
        capture_output=True,
        check=True,
    )
    assert remote.stdout == local.stdout
    assert json.loads(remote.stdout)["outcome"] == "COMPLETED"
