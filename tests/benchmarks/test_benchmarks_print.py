"""The lockstep and SIL benchmarks run at a tiny size and print their figures (no timing is
asserted: these VMs are shared and their speed changes from run to run)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parents[2] / "benchmarks"


def _run(script: str, *args: str) -> str:
    res = subprocess.run(
        [sys.executable, str(BENCH / script), *args],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=BENCH,
    )
    assert res.returncode == 0, res.stderr[-3000:]
    return res.stdout


def test_lockstep_benchmark_prints_the_floor_the_overheads_and_their_ratios():
    serve = f"{sys.executable} -m mjtestbed.sut.serve direct {{endpoint}}"
    out = _run(
        "lockstep.py", "--episodes", "1", "--echo-trips", "50", "--clients", "python",
        "--sut-cmd", serve, "--no-encoding",
    )  # fmt: skip
    assert re.search(r"machine: \d+ cores, 0 busy loops beside, load average \[", out)
    assert re.search(r"echo floor \(python client, 50 round trips .* median [\d.]+ µs", out)
    for case in ("python", "python_fixed_spin", "python_no_spin", "sut_cmd_1"):
        line = next(x for x in out.splitlines() if x.startswith(f"{case} "))
        assert re.search(r"µs +-?[\d.]+x +[\d.]+ s +\d+%", line), line  # overhead, ratio, speed


def test_sil_benchmark_prints_the_cpu_budget_late_ticks_and_the_sleep_reference():
    out = _run(
        "sil.py", "--entities", "20", "--budget-duration", "0.5",
        "--skip", "tick", "receivers", "session", "latency", "backpressure",
    )  # fmt: skip
    assert re.search(r"machine: \d+ CPUs, load average [\d.]+ before", out)
    line = next(x for x in out.splitlines() if x.startswith("budget, 21 entities at 60 Hz"))
    assert re.search(r"load average [\d.]+ before, [\d.]+ after, [\d.]+-[\d.]+ during\)", line)
    assert re.search(r"CPU per tick [\d.]+ % of the period \(kernel [\d.]+ %, codec [\d.]+ %", line)
    assert re.search(r"late ticks \d+ of 30 \([\d.]+ %", line)
    assert re.search(r"a sleep loop alone: CPU [\d.]+ %, late ticks \d+ of 30$", line)


def test_sil_benchmark_refuses_too_many_entities_in_one_line():
    res = subprocess.run(
        [sys.executable, str(BENCH / "sil.py"), "--entities", "1001", "--quick"],
        capture_output=True, text=True, timeout=120, cwd=BENCH,
    )  # fmt: skip
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert "--entities 1001: " in res.stderr and "less than or equal to 1000" in res.stderr
