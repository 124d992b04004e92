"""A statistical check on too few runs says so instead of passing or failing: the README's tour
(``experiment b --runs 4``) prints no FAIL."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

from mjtestbed.experiments.stats import MIN_SAMPLES, NOT_JUDGED, judged

ROOT = Path(__file__).resolve().parents[2]


def test_a_check_on_fewer_samples_than_a_verdict_needs_is_not_judged():
    check = {"name": "shares inside the CI", "passed": False, "detail": "4 draws, KS p = 0.02"}
    few = judged(check, MIN_SAMPLES - 1)
    assert few["passed"] is None and few["name"] == check["name"]
    assert few["detail"].endswith("; 4 draws, KS p = 0.02"), few["detail"]
    assert judged(check, MIN_SAMPLES) == check  # enough: the verdict stands, FAIL included


def test_the_readme_tour_experiment_prints_no_fail(tmp_path):
    tour = re.search(r"<!-- tour -->\n```bash\n(.*?)```", (ROOT / "README.md").read_text(), re.S)
    line = next(ln for ln in tour.group(1).splitlines() if " experiment b " in ln)
    args = line.split()[1:]  # `mjtestbed experiment b --physics kinematic --runs 4 ...`
    env = {**os.environ, "MUJOCO_GL": "disable", "PYTHONPATH": str(ROOT)}
    proc = subprocess.run(
        [sys.executable, "-m", "mjtestbed", *args], cwd=tmp_path, env=env, capture_output=True,
        text=True, timeout=300, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "FAIL" not in proc.stdout and "failed" not in proc.stderr, proc.stdout + proc.stderr
    rows = [ln for ln in proc.stdout.splitlines() if "Kolmogorov-Smirnov" in ln]
    assert len(rows) == 1 and f"| {NOT_JUDGED} |" in rows[0], rows
    assert "not enough runs to judge" in proc.stderr, proc.stderr
