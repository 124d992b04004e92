"""What a SUT author meets (issue 33): a port in use, a refused greeting, the start timeout and
``--fail-on-fault``, each driven by a real client subprocess and the real ``mjtestbed`` CLI."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time

import pytest
from sut_helpers import FAULTY, PY_CLIENT, py_cmd

from mjtestbed.kernel import run_episode
from mjtestbed.runtime.resources import EXIT_PORT_IN_USE, EXIT_SUT_FAULT
from mjtestbed.sut.remote import RemoteSut, SutLink, close_worker_suts, worker_sut


def _cli(*args: str, timeout: float = 180, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "mjtestbed", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
    )


@pytest.mark.parametrize(
    "command",
    [
        ["episode", "run", "--physics", "kinematic"],
        ["experiment", "b", "--runs", "1", "--physics", "kinematic", "--no-progress"],
    ],
)
def test_a_sut_endpoint_in_use_exits_69_in_one_line(command, tmp_path):
    with socket.socket() as holder:  # another program holds the port
        holder.bind(("127.0.0.1", 0))
        holder.listen()
        port = holder.getsockname()[1]
        extra = ["--out", str(tmp_path / "b")] if command[0] == "experiment" else []
        res = _cli(*command, *extra, "--sut-endpoint", f"tcp://127.0.0.1:{port}")
    assert res.returncode == EXIT_PORT_IN_USE, res.stderr
    assert "Traceback" not in res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "port already in use" in lines[0]
    assert f"tcp://127.0.0.1:{port}" in lines[0]


@pytest.mark.parametrize(
    ("mode", "kind", "reason"),
    [
        ("old_protocol", "protocol", "protocol 'mjtestbed-lockstep/0' is not"),
        ("junk_hello", "malformed", "the first frame must be a hello; got a malformed frame"),
    ],
)
def test_a_refused_sut_is_told_why_at_once_before_it_is_stopped(
    direct_config, mode, kind, reason, tmp_path, monkeypatch
):
    log = tmp_path / "reject.txt"
    monkeypatch.setenv("FAULTY_SUT_LOG", str(log))
    link = SutLink(cmd=py_cmd(FAULTY, mode), connect_timeout_s=20.0)
    with RemoteSut(link) as sut:
        t0 = time.monotonic()
        summary = run_episode(direct_config, 10, sut=sut)
        elapsed = time.monotonic() - t0
        assert sut.pid is None  # stopped, so the next episode launches it afresh
    assert summary.sut_fault == kind
    assert elapsed < 10.0, elapsed  # at once, not at the 20 s connect timeout
    assert reason in log.read_text()  # it read its reject (and exited on it)


def test_start_timeout_flag_and_fail_on_fault_on_episode_run():
    sut = ["--sut-cmd", py_cmd(FAULTY, "slow_start"), "--sut-start-timeout", "0.5"]
    base = ["episode", "run", "--physics", "kinematic", "--seed", "3", "--json", *sut]
    env = {**os.environ, "FAULTY_SUT_SLEEP_S": "1.5"}  # past the 0.5 s start timeout
    failing = _cli(*base, "--fail-on-fault", env=env)
    assert failing.returncode == EXIT_SUT_FAULT, failing.stderr
    summary = json.loads(failing.stdout)  # the summary is still printed
    assert summary["sut_fault"] == "start_timeout"
    assert "no ready for episode 0 within 0.5 s" in summary["reason"]
    assert "1 episode(s) ended SUT_FAULT (--fail-on-fault)" in failing.stderr
    assert "Traceback" not in failing.stderr
    lenient = _cli(*base, env=env)  # without the flag a fault is an outcome, exit 0
    assert lenient.returncode == 0, lenient.stderr
    assert json.loads(lenient.stdout) == summary


def test_fail_on_fault_passes_a_clean_sut_and_fails_an_experiment_with_a_fault(tmp_path):
    clean = _cli(
        "episode", "run", "--physics", "kinematic", "--seed", "3", "--json",
        "--sut-cmd", py_cmd(PY_CLIENT), "--fail-on-fault",
    )  # fmt: skip
    assert clean.returncode == 0, clean.stderr
    assert json.loads(clean.stdout)["outcome"] == "COMPLETED"
    exp = _cli(
        "experiment", "b", "--runs", "1", "--physics", "kinematic", "--workers", "1",
        "--no-progress", "--json", "--out", str(tmp_path / "b"),
        "--sut-cmd", py_cmd(FAULTY, "wrong_tick"), "--fail-on-fault",
    )  # fmt: skip
    assert exp.returncode == EXIT_SUT_FAULT, exp.stderr
    results = json.loads(exp.stdout)  # the outputs came first
    assert sum(results[c]["sut_faults"] for c in ("permissive", "contested")) == 1
    assert (tmp_path / "b" / "tables.md").is_file()


def test_fail_on_fault_on_a_campaign(tmp_path):
    space = tmp_path / "space.toml"
    space.write_text(
        'name = "fault"\nphysics = "kinematic"\n[overrides]\n"mission.max_ticks" = 40\n'
        '[[parameters]]\nname = "p"\nkey = "logistics.interdiction_rate"\nlow = 0.0\n'
        'high = 0.5\n[[requirements]]\nname = "fuel"\nformula = "always (fuel_pct >= 1)"\n'
    )
    res = _cli(
        "campaign", "run", str(space), "--budget", "2", "--workers", "1", "--no-progress",
        "--json", "--out", str(tmp_path / "c"), "--sut-cmd", py_cmd(FAULTY, "old_protocol"),
        "--fail-on-fault",
    )  # fmt: skip
    assert res.returncode == EXIT_SUT_FAULT, res.stderr
    assert json.loads(res.stdout)["sut_faults"] == 2
    assert "2 episode(s) ended SUT_FAULT" in res.stderr


def test_a_reused_sut_link_keeps_one_launched_sut_until_closed(direct_config):
    """What the guide says of ``run_episode(..., sut_link=SutLink(cmd=...))`` called again."""
    link = SutLink(cmd=py_cmd(PY_CLIENT))
    first = run_episode(direct_config, 10, sut_link=link)
    sut = worker_sut(link)
    pid = sut.pid
    second = run_episode(direct_config, 11, sut_link=SutLink(cmd=py_cmd(PY_CLIENT)))  # equal
    assert worker_sut(link) is sut and sut.pid == pid  # the same process, one connection
    assert sut.stats["launches"] == 1
    assert [first.outcome.value, second.outcome.value] == ["COMPLETED", "COMPLETED"]
    assert second.to_dict() == run_episode(direct_config, 11).to_dict()  # its episode 1
    close_worker_suts()
    assert sut.pid is None  # stopped
