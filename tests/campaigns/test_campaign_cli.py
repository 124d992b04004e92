"""``mjtestbed campaign run`` and ``episode run --case``: real subprocesses, episodes and files."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mjtestbed.errors import ConfigError
from mjtestbed.kernel.config import default_config_path

EXE = [sys.executable, "-m", "mjtestbed"]
ENV = {**os.environ, "MUJOCO_GL": "disable"}

SPACE = f"""
name = "tiny"
description = "Short contested supply runs for tests."
base = "{default_config_path().as_posix()}"
physics = "kinematic"

[overrides]
"mission.max_ticks" = 250
"logistics.initial_fuel_pct" = 40.0

[[parameters]]
name = "interdiction"
key = "logistics.interdiction_rate"
low = 0.0
high = 0.9
unit = "1"

[[parameters]]
name = "planner_reserve"
key = "greedy_request_pct"
type = "choice"
distribution = "categorical"
choices = [10.0, 30.0]

[[requirements]]
name = "fuel_reserve"
formula = "always (fuel_pct >= 1)"
"""


def _run(*args: str, timeout: float = 240) -> subprocess.CompletedProcess:
    return subprocess.run(
        [*EXE, *args], capture_output=True, text=True, env=ENV, timeout=timeout, check=False
    )


def _invoke(*args: str):
    """The CLI in this process (for error paths; main() turns the error into one line)."""
    from typer.testing import CliRunner

    from mjtestbed.cli import app

    return CliRunner().invoke(app, list(args))


def _campaign_args(space: Path, out: Path, *extra: str) -> list[str]:
    return [
        "campaign",
        "run",
        str(space),
        "--budget",
        "8",
        "--seed",
        "3",
        "--workers",
        "1",
        "--out",
        str(out),
        "--no-progress",
        *extra,
    ]


@pytest.fixture(scope="session")
def space_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("space") / "tiny.toml"
    path.write_text(SPACE)
    return path


@pytest.fixture(scope="session")
def campaign(space_file, tmp_path_factory) -> tuple[Path, dict]:
    """One finished optuna campaign (8 kinematic episodes, batches of 2)."""
    out = tmp_path_factory.mktemp("campaign") / "c"
    args = _campaign_args(
        space_file,
        out,
        "--method",
        "optuna",
        "--option",
        "batch=2",
        "--require",
        "eventually (dist_to_goal_m <= 4)",
        "--json",
    )
    proc = _run(*args)
    assert proc.returncode == 0, proc.stderr
    return out, json.loads(proc.stdout)


def test_campaign_outputs(campaign):
    out, summary = campaign
    assert list(summary)[:4] == ["evaluations", "violations", "min_robustness", "p_violation"]
    assert summary["evaluations"] == 8
    assert set(summary["p_violation"]) >= {"estimate", "ci_low", "ci_high", "method"}
    rows = [json.loads(x) for x in (out / "cases.jsonl").read_text().splitlines()]
    assert len(rows) == 8
    for r in rows:
        assert {"seed", "params", "robustness", "outcome", "violated", "mode"} <= set(r)
        assert r["robustness"] == min(r["requirements"].values())
        assert (r["robustness"] < 0) == (r["violated"] is not None)
        assert (out / r["case_file"]).is_file()
    assert summary["violations"] == sum(r["robustness"] < 0 for r in rows)
    assert summary["violations"] > 0  # 40 % fuel and up to 90 % interdiction: some starve
    assert sum(summary["modes"].values()) == summary["violations"]
    report = (out / "report.md").read_text()
    for part in ("## Failure modes", "## Counterexamples", "robustness.png", "failure_map.png"):
        assert part in report
    assert (out / "failure_map.png").stat().st_size > 1000


def test_case_replay_is_identical(campaign, tmp_path, monkeypatch):
    """Replayed in this process, a case of the campaign's subprocess gives the same bits."""
    out, _ = campaign
    rows = [json.loads(x) for x in (out / "cases.jsonl").read_text().splitlines()]
    worst = min(rows, key=lambda r: r["robustness"])
    rrd = tmp_path / "case.rrd"
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path))
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path))
    run = _invoke(
        "episode", "run", "--case", str(out / worst["case_file"]), "--record", str(rrd), "--json"
    )
    assert run.exit_code == 0, run.output
    res = json.loads(run.stdout)
    assert res["replay"]["identical"] is True
    assert res["robustness"] == worst["robustness"]  # bit for bit (JSON floats round-trip)
    assert res["outcome"] == worst["outcome"]
    assert res["signals_digest"] == worst["signals_digest"]
    assert rrd.stat().st_size > 0
    # a tampered case is reported as different (exit status 1); options that would change the
    # episode are refused
    tampered = tmp_path / "tampered.toml"
    text = (out / worst["case_file"]).read_text()
    tampered.write_text(text.replace(f"robustness = {worst['robustness']!r}", "robustness = 7.5"))
    bad = _invoke("episode", "run", "--case", str(tampered))
    assert bad.exit_code == 1
    assert "replay differs: robustness: campaign 7.5" in bad.stderr
    clash = _invoke("episode", "run", "--case", str(tampered), "--sut", "direct")
    assert isinstance(clash.exception, ConfigError)
    assert "--case fixes the whole episode; drop --sut" in str(clash.exception)


@pytest.mark.slow
def test_resume_after_interruption(campaign, space_file, tmp_path):
    """A campaign process stopped by SIGINT keeps its episodes; --resume ends it as the reference
    campaign (another process) ended, case for case."""
    ref_out, _ = campaign
    out = tmp_path / "c"
    args = _campaign_args(
        space_file,
        out,
        "--method",
        "optuna",
        "--option",
        "batch=2",
        "--require",
        "eventually (dist_to_goal_m <= 4)",
    )
    proc = subprocess.Popen(
        [*EXE, *args],
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        # a background shell starts jobs with SIGINT ignored, and children inherit that
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    store = out / "episodes.jsonl"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if store.is_file() and store.read_text().count("\n") >= 2:
            break
        time.sleep(0.02)
    if proc.poll() is not None:
        pytest.fail(f"the campaign ended before it could be interrupted: {proc.communicate()}")
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "--resume" in err
    saved = store.read_bytes()
    assert 2 <= saved.count(b"\n") < 8
    assert not (out / "report.md").exists()

    again = _invoke(*args)
    assert isinstance(again.exception, ConfigError) and "pass --resume" in str(again.exception)
    done = _invoke(*args, "--resume")
    assert done.exit_code == 0, done.output
    assert store.read_bytes().startswith(saved)  # nothing finished was lost or run twice
    assert store.read_text().count("\n") == 8
    # the resumed campaign is the uninterrupted one, case for case
    assert (out / "cases.jsonl").read_text() == (ref_out / "cases.jsonl").read_text()


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (("high = 0.9", "high = 0.0"), r"parameters\.0: empty range: low=0\.0 is not below"),
        (
            ('key = "logistics.interdiction_rate"', 'key = "logistics.interdiction"'),
            r"parameters\.0 \('interdiction'\): key 'logistics\.interdiction'",
        ),
        (('type = "choice"', 'type = "int"'), r"parameters\.1: type 'int' choices must be"),
        (('unit = "1"', 'unit = "1"\nstep = 0.1'), r"parameters\.0\.step: Extra inputs"),
        (
            ("(fuel_pct >= 1)", "(fuel_pct >= 1"),
            r"requirement 'fuel_reserve' .*syntax error at "
            "column 22",
        ),
        (("(fuel_pct >= 1)", "(fuel >= 1)"), "unknown signal 'fuel' at column 9"),
    ],
)
def test_bad_space_is_one_clear_error(tmp_path, edit, match):
    path = tmp_path / "bad.toml"
    path.write_text(SPACE.replace(*edit))
    res = _invoke(*_campaign_args(path, tmp_path / "o"))
    assert isinstance(res.exception, ConfigError), res.output
    assert re.search(match, str(res.exception)), str(res.exception)


def test_errors_print_one_line_without_traceback(space_file, tmp_path):
    bad = _run(
        *_campaign_args(space_file, tmp_path / "o", "--require", "eventually[9:3] (fuel_pct <= 1)")
    )
    assert bad.returncode == 2
    assert "Traceback" not in bad.stderr and bad.stderr.count("\n") == 1
    assert "requirement 'require-1'" in bad.stderr and "at column 11" in bad.stderr
    res = _invoke(*_campaign_args(space_file, tmp_path / "o", "--method", "anneal"))
    assert "method='anneal' is unknown" in str(res.exception)


@pytest.mark.slow
def test_external_sut_gives_the_same_cases(campaign, space_file, tmp_path):
    """The greedy SUT served over the lockstep protocol scores exactly as the built-in one."""
    ref_out, _ = campaign
    out = tmp_path / "ext"
    serve = f"{sys.executable} -m mjtestbed.sut.serve greedy {{endpoint}}"
    args = _campaign_args(
        space_file,
        out,
        "--method",
        "optuna",
        "--option",
        "batch=2",
        "--require",
        "eventually (dist_to_goal_m <= 4)",
        "--sut-cmd",
        serve,
    )
    args[args.index("8")] = "2"  # the first optuna batch of the reference campaign
    proc = _run(*args)
    assert proc.returncode == 0, proc.stderr
    ours = [json.loads(x) for x in (out / "cases.jsonl").read_text().splitlines()]
    ref = [json.loads(x) for x in (ref_out / "cases.jsonl").read_text().splitlines()][:2]
    keys = ("seed", "params", "robustness", "outcome", "signals_digest")
    assert [{k: r[k] for k in keys} for r in ours] == [{k: r[k] for k in keys} for r in ref]
    case = (out / "cases" / "0000.toml").read_text()
    assert "[sut_link]" in case and "mjtestbed.sut.serve" in case


def test_soil_options_put_every_case_on_that_soil_and_a_searched_field_is_refused(
    space_file, tmp_path
):
    out = tmp_path / "soil"
    args = _campaign_args(space_file, out, "--soil-climate", "wet", "--soil-rain", "10,8")
    args[args.index("8")] = "1"  # one case
    proc = _run(*args)
    assert proc.returncode == 0, proc.stderr
    (case,) = [json.loads(x) for x in (out / "cases.jsonl").read_text().splitlines()]
    from mjtestbed.campaigns.cases import load_case

    soil = load_case(out / "cases" / "0000.toml").episode["terrain"]["soil"]
    assert (soil["climate"], soil["rain_mm_h"], soil["rain_h"]) == ("wet", 10.0, 8.0), case
    clash = ("--soil-climate", "wet", "--out", str(tmp_path / "clash"))
    res = _invoke("campaign", "run", "soil_weather", *clash)
    assert isinstance(res.exception, ConfigError)
    assert "searches terrain.soil.climate itself" in str(res.exception)
