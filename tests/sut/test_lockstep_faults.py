"""A faulty SUT ends its episode with SUT_FAULT and a reason; the sweep goes on."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest
from sut_helpers import FAULTY, PY_CLIENT, py_cmd

from mjtestbed.experiments.runner import Task, run_tasks
from mjtestbed.kernel import run_episode
from mjtestbed.kernel.episode import episode_task
from mjtestbed.sut.remote import RemoteSut, SutLink

FAST = {"deadline_s": 0.5, "connect_timeout_s": 2.0, "start_timeout_s": 5.0}


def _sweep(direct_config, mode, n=3, **link):
    """``n`` episodes through the runner with a faulty SUT that misbehaves in episode 0."""
    sut_link = SutLink(cmd=py_cmd(FAULTY, mode), **{**FAST, **link}).to_dict()
    episode = direct_config.model_dump(mode="json")
    tasks = [
        Task(f"run/{i}", {"episode": episode, "sut_link": sut_link}, seed=10 + i) for i in range(n)
    ]
    return run_tasks(episode_task, tasks, workers=1, progress=False)


@pytest.mark.parametrize(
    ("mode", "kind", "words"),
    [
        ("late", "deadline", "no command for tick 20 within 0.5 s"),
        ("wrong_tick", "wrong_tick", "the command is for tick 19, not 20"),
        ("malformed", "malformed", "malformed frame"),
        ("exit", "exited", "exited with code 3"),
        ("silent", "connect_timeout", "no SUT said hello"),
        ("old_protocol", "protocol", "mjtestbed-lockstep/0"),
        ("junk_hello", "malformed", "the first frame must be a hello"),
        ("slow_start", "start_timeout", "no ready for episode 0 within 0.5 s"),
        ("wrong_scenario", "invalid", "for scenario 'someone_else', not "),
        ("wrong_time", "invalid", "sim_time_s=2.1 is not the observation's 2.0"),
        ("no_version", "invalid", "schema_version is missing"),
    ],
)
def test_each_fault_ends_its_episode_and_the_sweep_goes_on(
    direct_config, mode, kind, words, monkeypatch
):
    monkeypatch.setenv("FAULTY_SUT_SLEEP_S", "1.5")  # slow_start: past a 0.5 s start timeout
    results = _sweep(direct_config, mode, start_timeout_s=0.5)
    first, rest = results[0], results[1:]
    assert first["outcome"] == "SUT_FAULT"
    assert first["sut_fault"] == kind
    assert words in first["reason"]
    if mode in ("silent", "old_protocol", "junk_hello"):  # every episode meets the same SUT
        assert [r["sut_fault"] for r in rest] == [kind] * len(rest)
    else:
        expected = [run_episode(direct_config, 10 + i).to_dict() for i in (1, 2)]
        assert rest == expected  # later episodes are undisturbed, byte for byte


def test_a_late_reply_is_dropped_as_stale_and_the_next_episode_is_clean(direct_config):
    link = SutLink(endpoint="tcp://127.0.0.1:*", **FAST)
    with RemoteSut(link) as sut:
        proc = subprocess.Popen(
            [sys.executable, str(FAULTY), "late", sut.endpoint],
            env={"FAULTY_SUT_SLEEP_S": "0.8", "PATH": ""},
        )
        try:
            first = run_episode(direct_config, 10, sut=sut)
            second = run_episode(direct_config, 11, sut=sut)
        finally:
            sut.close()
            proc.wait(10)
    assert first.sut_fault == "deadline"
    assert sut.stats["stale"] >= 1  # the answer to tick 20 came after the deadline
    assert second.to_dict() == run_episode(direct_config, 11).to_dict()


def test_ten_thousand_malformed_replies_are_all_counted(direct_config):
    link = SutLink(cmd=py_cmd(FAULTY, "spam"), **FAST)
    with RemoteSut(link) as sut:
        first = run_episode(direct_config, 10, sut=sut)
        second = run_episode(direct_config, 11, sut=sut)
        sut.drain()
        counted = sut.stats["malformed"] + sut.stats["invalid"]
    assert first.sut_fault == "malformed"
    assert second.outcome.value == "COMPLETED"
    assert counted == 10_000


def test_kill_9_mid_sweep_then_resume_reruns_nothing(direct_config, tmp_path):
    out = tmp_path / "b"
    cmd = [
        sys.executable, "-m", "mjtestbed", "experiment", "b", "--runs", "2", "--physics",
        "kinematic", "--workers", "1", "--no-progress", "--out", str(out), "--json",
        "--sut-deadline", "0.5", "--sut-cmd", py_cmd(FAULTY, "kill"),
    ]  # fmt: skip
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    lines = (out / "episodes.jsonl").read_text().splitlines()
    records = [json.loads(line) for line in lines]
    outcomes = [r["result"]["outcome"] for r in records]
    assert len(records) == 4
    assert outcomes.count("SUT_FAULT") == 1
    fault = next(r["result"] for r in records if r["result"]["outcome"] == "SUT_FAULT")
    assert fault["sut_fault"] in ("disconnected", "exited")
    summary = json.loads(res.stdout)
    faults = sum(summary[c]["sut_faults"] for c in ("permissive", "contested"))
    assert faults == 1
    again = subprocess.run([*cmd, "--resume"], capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert (out / "episodes.jsonl").read_text().splitlines() == lines


def test_a_second_sut_on_the_same_link_is_rejected(direct_config):
    with RemoteSut(SutLink(cmd=py_cmd(PY_CLIENT), **FAST)) as sut:
        sut.prepare()  # the launched client is the link's SUT
        intruder = subprocess.Popen(
            [sys.executable, str(PY_CLIENT), sut.endpoint], stderr=subprocess.PIPE, text=True
        )
        outcomes = []
        while intruder.poll() is None and len(outcomes) < 20:  # until it has been turned away
            outcomes.append(run_episode(direct_config, 12, sut=sut).outcome.value)
        _, err = intruder.communicate(timeout=30)
    assert set(outcomes) == {"COMPLETED"}
    assert intruder.returncode == 2
    assert "already has a SUT" in err


def test_a_slow_answer_costs_at_most_the_spin_in_cpu(direct_config, monkeypatch):
    """A wait polls without sleeping for ``spin_s`` only, then sleeps; results do not change."""
    monkeypatch.setenv("FAULTY_SUT_SLEEP_S", "0.6")  # tick 20 of episode 0, inside the deadline
    cpu, summaries = {}, {}
    expected = run_episode(direct_config, 10).to_dict()  # also warms this process's caches
    for spin_s in (0.0, 0.15):
        link = SutLink(cmd=py_cmd(FAULTY, "late"), deadline_s=5.0, spin_s=spin_s)
        with RemoteSut(link, adaptive_spin=False) as sut:  # the fixed spin, whatever the load
            sut.prepare()  # launched and connected outside the measured episode
            t0 = time.thread_time()
            summaries[spin_s] = run_episode(direct_config, 10, sut=sut).to_dict()
            cpu[spin_s] = time.thread_time() - t0
    assert summaries[0.0] == summaries[0.15] == expected
    extra = cpu[0.15] - cpu[0.0]
    assert 0.04 < extra < 0.4, cpu  # it spun at tick 20, but not for the whole 0.6 s
