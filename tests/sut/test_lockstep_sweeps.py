"""External SUTs in sweeps: one SUT per worker, same results as in-process, nothing left running;
the CLI's external-SUT flags and their errors."""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import time

import psutil
import pytest
from sut_helpers import PY_CLIENT, py_cmd

from mjtestbed.cli.options import SUT_SPIN_US, sut_link_of
from mjtestbed.errors import ConfigError
from mjtestbed.experiments.b import run_b
from mjtestbed.experiments.config import load_experiment_config, parse_experiment_config
from mjtestbed.sut.remote import SutLink


def _small_b():
    cfg = load_experiment_config("b", None)
    return parse_experiment_config("b", {**cfg.model_dump(mode="json"), "runs": 2})


def _sut_processes() -> list[str]:
    """Command lines of this process's descendants that are SUTs."""
    out = []
    for p in psutil.Process().children(recursive=True):
        try:
            cmd = " ".join(p.cmdline())
        except psutil.Error:
            continue
        if "mjtestbed.sut.serve" in cmd and p.status() != psutil.STATUS_ZOMBIE:
            out.append(cmd)
    return out


def test_two_workers_one_sut_each_match_in_process_and_leave_nothing():
    cfg = _small_b()
    link = SutLink(cmd=f"{sys.executable} -m mjtestbed.sut.serve greedy {{endpoint}}").to_dict()
    remote = run_b(cfg, physics="kinematic", workers=2, progress=False, sut_link=link)
    local = run_b(cfg, physics="kinematic", workers=1, progress=False)
    for cond in ("permissive", "contested"):
        assert remote[cond] == local[cond]
    deadline = time.monotonic() + 10
    while _sut_processes() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _sut_processes(), "a SUT process outlived the sweep"


def test_a_launched_sut_dies_with_the_testbed_killed_by_sigkill(tmp_path):
    pid_file = tmp_path / "sut.pid"
    code = (
        "import sys, time\n"
        "from mjtestbed.sut.remote import RemoteSut, SutLink\n"
        f"sut = RemoteSut(SutLink(cmd={py_cmd(PY_CLIENT)!r}))\n"
        "sut.prepare()\n"
        f"open({str(pid_file)!r}, 'w').write(str(sut.pid))\n"
        "time.sleep(120)\n"
    )
    parent = subprocess.Popen([sys.executable, "-c", code])
    deadline = time.monotonic() + 60
    while not (pid_file.is_file() and pid_file.read_text()) and time.monotonic() < deadline:
        time.sleep(0.1)
    sut_pid = int(pid_file.read_text())
    assert psutil.pid_exists(sut_pid)
    os.kill(parent.pid, signal.SIGKILL)
    parent.wait(10)
    gone_by = time.monotonic() + 10
    while psutil.pid_exists(sut_pid) and time.monotonic() < gone_by:
        try:
            if psutil.Process(sut_pid).status() == psutil.STATUS_ZOMBIE:
                break
        except psutil.NoSuchProcess:
            break
        time.sleep(0.05)
    alive = psutil.pid_exists(sut_pid) and psutil.Process(sut_pid).status() != "zombie"
    assert not alive, "the SUT outlived the process that launched it"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_cli_sut_endpoint_waits_for_a_running_sut():
    endpoint = f"tcp://127.0.0.1:{_free_port()}"
    client = subprocess.Popen([sys.executable, str(PY_CLIENT), endpoint])
    try:
        res = subprocess.run(
            [
                sys.executable,
                "-m",
                "mjtestbed",
                "episode",
                "run",
                "--seed",
                "4",
                "--backend",
                "kinematic",
                "--set",
                "sut=direct",
                "--sut-endpoint",
                endpoint,
                "--json",
            ],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert res.returncode == 0, res.stderr
        assert json.loads(res.stdout)["outcome"] == "COMPLETED"
        assert client.wait(30) == 0  # the testbed said shutdown at the end of the run
    finally:
        client.kill()
        client.wait()


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["episode", "run", "--sut", "direct", "--sut-cmd", "x {endpoint}"], "give one or the"),
        (["episode", "run", "--sut-cmd", "prog"], "must contain {endpoint}"),
        (
            ["episode", "run", "--sut-cmd", "x {endpoint}", "--sut-spin-us", "-3"],
            "--sut-spin-us=-3.0 must be a number of µs",
        ),
        (["experiment", "a", "--sut-cmd", "x {endpoint}"], "experiment a drives no SUT"),
        (
            ["episode", "run", "--sut-cmd", "/nonexistent/sut {endpoint}"],
            "could not start '/nonexistent/sut'",
        ),
    ],
)
def test_cli_refuses_bad_external_sut_flags_in_one_line(args, words, tmp_path):
    res = subprocess.run(
        [sys.executable, "-m", "mjtestbed", *args, "--out", str(tmp_path / "o")]
        if args[0] == "experiment"
        else [sys.executable, "-m", "mjtestbed", *args, "--backend", "kinematic"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 2, res.stderr
    assert words in " ".join(res.stderr.split())
    assert "Traceback" not in res.stderr


@pytest.mark.parametrize(
    ("fields", "words"),
    [
        ({"endpoint": "127.0.0.1:5"}, "must be a ZeroMQ endpoint"),
        ({"cmd": "x {endpoint}", "deadline_s": 0}, "deadline_s=0 must be"),
        ({"cmd": "x {endpoint}", "connect_timeout_s": float("inf")}, "connect_timeout_s=inf"),
        ({"cmd": "x {endpoint}", "spin_s": -0.1}, "spin_s=-0.1 must be"),
        ({"cmd": "'unclosed {endpoint}"}, "does not parse"),
        ({}, "needs --sut-cmd or --sut-endpoint"),
    ],
)
def test_sut_link_names_the_bad_field(fields, words):
    with pytest.raises(ConfigError, match=re.escape(words)):
        SutLink(**fields)


def test_sut_spin_flag_reaches_the_link_and_defaults_to_the_links_default():
    assert SUT_SPIN_US / 1e6 == SutLink.spin_s  # the CLI's default is the API's
    link = sut_link_of("x {endpoint}", None, 1.0, 10.0, 250.0)
    assert link.spin_s == 0.00025
    assert sut_link_of("x {endpoint}", None, 1.0, 10.0, 0.0).spin_s == 0.0
