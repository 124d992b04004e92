"""External SUTs in lockstep give the in-process summaries byte for byte.

The reference clients (Python without mjtestbed, C++) against the built-in ``direct``, and the
``serve`` adapter against the built-in planners on both physics backends.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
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


def _hard_poses(sut, n: int) -> list[tuple[float, float, float]]:
    """Poses near the route's start where the follower's ``max(0, cos e) ** 2`` (the C
    library's ``pow``) is not ``c * c`` (about one value in a thousand), its speed not capped."""
    ctx = sut.context
    rng = np.random.default_rng(4)
    (x0, y0), (gx, gy) = ctx.start_xy, ctx.goal_xy
    poses = []
    while len(poses) < n:
        x, y = x0 + rng.normal(0.0, 0.5), y0 + rng.normal(0.0, 0.5)
        # the yaw that leaves about this heading error toward the look-ahead point (the route's
        # far end on a straight two-point route of the direct driver) ...
        yaw = math.atan2(gy - y, gx - x) - float(rng.uniform(-0.6, 0.6))
        # ... and the error the follower computes from it
        err = (math.atan2(gy - y, gx - x) - yaw + math.pi) % (2.0 * math.pi) - math.pi
        c = max(0.0, math.cos(err))
        if c**2 != c * c:
            poses.append((float(x), float(y), yaw))
    return poses


def test_cpp_client_squares_the_speed_as_python_does(direct_config, cpp_client):
    """The C++ client's speed is Python's ``c ** 2`` (the C library's ``pow``) to the last bit,
    also where that is not ``c * c``, which a compiler folds ``pow(c, 2.0)`` into."""
    from mjtestbed.kernel.backends import VehicleState
    from mjtestbed.kernel.kernel import EnvironmentLogicKernel
    from mjtestbed.sut.planners import DirectSut
    from mjtestbed.sut.remote import RemoteSut

    kernel = EnvironmentLogicKernel(direct_config, 3)
    kernel.reset()
    context = kernel.units[0].sut.context
    local = DirectSut()
    local.reset(context)
    with RemoteSut(SutLink(cmd=f"{cpp_client} {{endpoint}}")) as remote:
        remote.reset(context)
        checked = 0
        for x, y, yaw in _hard_poses(local, 40):
            half = yaw / 2.0
            tel = VehicleState((x, y, 0.0), (math.cos(half), 0.0, 0.0, math.sin(half)),
                               (0.0, 0.0, 0.0), 0.0, 0.0)  # fmt: skip
            want, got = local.observe(kernel.manifest, tel), remote.observe(kernel.manifest, tel)
            assert (got.forward_mps, got.yaw_rate_rps) == (want.forward_mps, want.yaw_rate_rps)
            checked += want.forward_mps > 0.0
    kernel.close()
    assert checked >= 20  # most of them drive (the others turn on the spot)
