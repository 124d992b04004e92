"""benchmarks/ros2bag.py runs at a tiny size and prints its figures (never a timing assert)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def test_the_benchmark_prints_its_figures(rerun_env):
    args = ["--entities", "3", "--minutes", "0.05"]
    proc = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "ros2bag.py"), *args, "--json"],
        capture_output=True, text=True, env=rerun_env, timeout=180, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    fig = json.loads(proc.stdout)
    assert (fig["ticks"], fig["manifests"], fig["vehicles"]) == (30, 31, 3)
    assert fig["floor_read_s"] > 0 and fig["floor_write_s"] > 0 and fig["export_s"] > 0
    # the ratio is of the unrounded times: the printed (rounded) ones bound it loosely
    ratio = fig["export_s"] / fig["floor_read_s"]
    assert fig["ratio_export_over_read"] == pytest.approx(ratio, rel=0.5)
    # per tick: /tf, /fleet/status and each vehicle's odometry; per tick but the spawn: /cmd_vel
    assert fig["messages"] == 3 + 31 * (2 + 3) + 30
