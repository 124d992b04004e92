"""``make demo`` speaks to a person: ``episode run`` prints a human summary; ``--json`` stays."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_episode_run_prints_a_human_summary_and_keeps_the_json(tmp_path: Path) -> None:
    rrd, out_json = tmp_path / "ep.rrd", tmp_path / "ep.json"
    cmd = [sys.executable, "-m", "mjtestbed", "episode", "run", "--seed", "3"]
    cmd += ["--physics", "kinematic", "--record", str(rrd), "--json-out", str(out_json)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    text = proc.stdout
    summary = json.loads(out_json.read_text(encoding="utf-8"))
    # The outcome in words, then fuel, services, the recording and the command that opens it.
    assert text.startswith(f"Supply run {summary['outcome']}: "), text
    assert f"after {summary['ticks']} ticks" in text
    fuel = summary["fuel_on_arrival_pct"]
    assert re.search(rf"fuel: +arrived with {fuel:.1f} %", text), text
    svc = summary["service"]
    assert f"{svc['success']} delivered, {svc['latency']} delayed, {svc['denial']} denied" in text
    assert f"recording: {rrd}" in text
    assert f"open it:   mjtestbed replay {rrd}" in text
    assert rrd.stat().st_size > 0
    assert "{" not in text, "the human summary is not JSON"
    # The machine form beside it: --json-out holds the --json object.
    assert {"outcome", "ticks", "service", "seed", "config_hash"} <= summary.keys()


def test_make_demo_prints_the_human_summary() -> None:
    # `make -n` lists the recipe without running it: the demo's episode is the human form.
    proc = subprocess.run(
        ["make", "-n", "demo"], cwd=ROOT, capture_output=True, text=True, timeout=60, check=False
    )
    assert proc.returncode == 0, proc.stderr
    episode = [ln for ln in proc.stdout.splitlines() if "mjtestbed episode run" in ln]
    assert len(episode) == 1 and "--record out/episode.rrd" in episode[0]
    assert "--json " not in episode[0] + " " and "--json-out out/episode.json" in episode[0]
    assert any("figures:" in ln for ln in proc.stdout.splitlines())


def test_human_summary_gives_litres_when_the_config_has_a_tank() -> None:
    from mjtestbed.cli.episode import human_summary

    s = {
        "outcome": "COMPLETED",
        "reason": "reached the goal at tick 300",
        "ticks": 300,
        "sim_time_s": 30.0,
        "sut": "greedy",
        "backend": "kinematic",
        "seed": 1,
        "scenario_id": "supply-run",
        "config_hash": "0" * 16,
        "fuel_on_arrival_pct": 40.0,
        "final_fuel_pct": 40.0,
        "burn_total_pct": 70.0,
        "refill_total_pct": 10.0,
        "service": {"success": 1, "denial": 0, "latency": 0},
        "distance_m": 150.0,
        "straight_distance_m": 130.0,
        "hull_collisions": 0,
        "mean_slip": 0.1,
    }
    plain = human_summary(s)
    meaning = ": sums over the run, in % of a full tank)"  # so a burn may pass 100 %
    assert f"arrived with 40.0 % (burnt 70.0 %, refilled 10.0 %{meaning}" in plain
    litres = human_summary(s, tank_l=400.0)
    assert (
        f"arrived with 40.0 % (160 L) (burnt 70.0 % (280 L), refilled 10.0 % (40 L){meaning}"
        in litres
    )
