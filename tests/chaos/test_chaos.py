"""Chaos suite: the real CLI in subprocesses, hit at seeded moments, then checked.

After every fault: no process of the run is left (tree walk and marker search), every finished
episode is on disk exactly once and equals the uninterrupted run's, and ``--resume`` (on one
worker, so worker-count independence is proven too) completes byte-identical to the
uninterrupted run. Corrupt records are reported with their line number and rerun.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import uuid
from pathlib import Path

import pytest
from harness import (
    SUT_CLIENT,
    Fault,
    Run,
    b_args,
    cli_env,
    count_lines,
    hit,
    kill_leftovers,
    mjt_argv,
    results_by_key,
    same_outputs,
    stored_keys,
    wait_for,
)

EPISODES = 8  # chaos_b.toml: 4 runs x 2 conditions
EXPECTED_PARENT = {"SIGKILL": -9, "SIGTERM": 143, "SIGINT": 130}
EXIT_WORKER_DIED = 70
EXIT_DISK_FULL = 74


def _run(args: list[str], **kw) -> Run:
    return Run(mjt_argv(*args), cli_env(uuid.uuid4().hex), **kw).start()


def _finish(run: Run, timeout: float = 240) -> tuple[int, str]:
    """Wait for the run, assert nothing of it is left, return its exit status and stderr."""
    code, _, err = run.wait(timeout)
    left = run.leftovers()
    kill_leftovers(left)
    assert not left, f"processes outlived the run: {[(p.pid, p.cmd[:90]) for p in left]}"
    return code, err


def _check_store(out: Path, reference: Path) -> dict[str, dict]:
    """Every stored episode once, each equal to the uninterrupted run's."""
    keys = stored_keys(out)
    assert len(keys) == len(set(keys)), f"an episode is stored twice: {keys}"
    got = results_by_key(out)
    ref = results_by_key(reference)
    for key, result in got.items():
        assert result == ref[key], f"episode {key} differs from the uninterrupted run"
    return got


def _resume_identical(out: Path, reference: Path) -> str:
    code, err = _finish(_run(b_args(out, "--resume", workers=1)))
    assert code == 0, err
    keys = stored_keys(out)
    assert sorted(keys) == sorted(stored_keys(reference)), "resume did not finish every episode"
    _check_store(out, reference)
    assert same_outputs(out, reference) == [], "resume is not byte-identical"
    return err


@pytest.fixture(scope="session")
def reference(tmp_path_factory) -> Path:
    """The uninterrupted run every faulted one is compared with."""
    out = tmp_path_factory.mktemp("chaos") / "reference"
    code, err = _finish(_run(b_args(out, workers=1)))
    assert code == 0, err
    assert count_lines(out / "episodes.jsonl") == EPISODES
    return out


def test_process_fault_keeps_finished_episodes_leaves_nothing_and_resumes(
    fault: Fault, reference, tmp_path
):
    out = tmp_path / "run"
    run = _run(b_args(out))
    who = hit(run, fault, out)
    code, err = _finish(run)
    stored = _check_store(out, reference)
    if who is None or (len(stored) == EPISODES and code == 0):
        pass  # the run finished before the fault landed: nothing to prove but cleanliness
    elif fault.target == "parent":
        assert code == EXPECTED_PARENT[fault.sig], err
    elif fault.sig == "SIGINT":  # workers and the forkserver leave Ctrl-C to the parent
        assert code == 0, err
    else:
        assert code == EXIT_WORKER_DIED, err
        line = err.strip().splitlines()[-1]
        assert "a worker process died" in line and "--resume" in line
    _resume_identical(out, reference)


def test_killed_sut_process_is_an_episode_fault_and_nothing_is_left(tmp_path):
    sut = f"--sut-cmd={sys.executable} {SUT_CLIENT} {{endpoint}}"
    ref = tmp_path / "ref"
    code, err = _finish(_run(b_args(ref, sut, workers=1)))
    assert code == 0, err
    out = tmp_path / "run"
    run = _run(b_args(out, sut, workers=1))
    assert hit(run, Fault("sut", "SIGKILL", 3, 0.02), out) is not None
    code, err = _finish(run)  # every SUT process gone with its worker
    assert code == 0, err  # the worker launches a new SUT and the sweep goes on
    got, want = _check_sut_store(out), results_by_key(ref)
    assert sorted(got) == sorted(want)
    differ = [k for k in got if got[k] != want[k]]
    assert len(differ) <= 1, differ  # at most the episode whose SUT was killed...
    for k in differ:  # ...and that one is the SUT's fault, not a crash or a hole
        assert got[k]["outcome"] == "SUT_FAULT", got[k]


def _check_sut_store(out: Path) -> dict[str, dict]:
    keys = stored_keys(out)
    assert len(keys) == len(set(keys)) == EPISODES
    return results_by_key(out)


def test_corrupt_records_are_reported_by_line_and_rerun(reference, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(reference, out)
    store = out / "episodes.jsonl"
    lines = store.read_bytes().split(b"\n")[:-1]
    altered = lines[2].replace(b'"ticks": ', b'"ticks": 1', 1)  # a bit flip: digest mismatch
    assert altered != lines[2]
    lines[2] = altered
    lines.insert(5, lines[4])  # a repeated record (line 6 repeats line 5)
    repeated = json.loads(lines[4])["key"]
    lines[-1] = lines[-1][: len(lines[-1]) // 2]  # a torn last line (line 9)
    store.write_bytes(b"\n".join(lines))
    err = " ".join(_resume_identical(out, reference).split())
    for n, why, then in (
        (3, "checksum mismatch", "its episode reruns"),
        (6, f"repeats episode {repeated!r} of line 5", "dropped, the episode stays stored once"),
        (9, "incomplete last line", "its episode reruns"),
    ):
        assert f"episodes.jsonl line {n}: corrupt record ({why}" in err, err
        assert then in err.split(f"line {n}: ", 1)[1].split("episodes.jsonl")[0]
    quarantine = (out / "episodes.jsonl.corrupt").read_text().splitlines()
    quarantined = [json.loads(x) for x in quarantine]
    assert [q["line"] for q in quarantined] == [3, 6, 9]


def _mount_tmpfs(path: Path, size: str) -> bool:
    path.mkdir(parents=True, exist_ok=True)
    res = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
        capture_output=True,
        check=False,
    )
    return res.returncode == 0


def test_disk_full_stops_cleanly_in_one_line_and_resumes(reference, tmp_path):
    disk = tmp_path / "disk"
    if _mount_tmpfs(disk, "12k"):  # a real full file system: three pages
        try:
            out = disk / "run"
            code, err = _finish(_run(b_args(out, workers=1)))
            stored = _check_store(out, reference)
            subprocess.run(["mount", "-o", "remount,size=8m", str(disk)], check=True)
            assert 0 < len(stored) < EPISODES
            line = err.strip().splitlines()[-1]
            assert code == EXIT_DISK_FULL, err
            assert line.startswith("error: disk full under") and "--resume" in line, line
            _resume_identical(out, reference)
        finally:
            subprocess.run(["umount", "-l", str(disk)], check=False)
    else:  # no mount here (not root): ENOSPC from the write call itself
        out = tmp_path / "run"
        wrapper = (
            "import errno, sys\n"
            "from mjtestbed.experiments import runner\n"
            "real, n = runner.EpisodeStore.append, [0]\n"
            "def append(self, rec):\n"
            "    n[0] += 1\n"
            f"    if n[0] > 3: raise OSError({errno.ENOSPC}, 'No space left on device')\n"
            "    real(self, rec)\n"
            "runner.EpisodeStore.append = append\n"
            "from mjtestbed.cli import main\n"
            "sys.argv[0] = 'mjtestbed'; main()\n"
        )
        run = Run([sys.executable, "-c", wrapper, *b_args(out)], cli_env(uuid.uuid4().hex))
        code, err = _finish(run.start())
        assert code == EXIT_DISK_FULL, err
        assert len(_check_store(out, reference)) == 3
        _resume_identical(out, reference)


def _sil(listener: socket.socket, *extra: str) -> Run:
    """A kinematic SIL session sending its manifests to ``listener``, once it is ticking."""
    port = listener.getsockname()[1]
    session = _run(
        [
            "sil", "--physics", "kinematic", "--duration", "60", "--rate", "20",
            "--telemetry-port", "0", "--command-port", "0", "--manifest-to", f"127.0.0.1:{port}",
            *extra,
        ]
    )  # fmt: skip
    listener.settimeout(120)
    listener.recv(65536)  # the first manifest: the runner is up and the kernel ticks
    assert wait_for(lambda: session.processes("mjtestbed.sil.session"), 10), "no runner seen"
    return session


def test_sil_runner_dies_with_a_killed_session_and_a_killed_runner_ends_it():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as listener:
        listener.bind(("127.0.0.1", 0))
        session = _sil(listener)
        session.proc.send_signal(signal.SIGKILL)
        code, _ = _finish(session)  # the runner went with it
        assert code == -9
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as listener:  # no stale manifests
        listener.bind(("127.0.0.1", 0))
        session = _sil(listener, "--json")
        os.kill(session.processes("mjtestbed.sil.session")[0].pid, signal.SIGKILL)
        code, err = _finish(session, timeout=60)  # ends at once, not after --duration
        assert code == 0 and "the physics runner exited" in err, err


def test_campaign_cases_and_episodes_corrupted_are_reported_and_rebuilt(tmp_path):
    def campaign(out: Path, *extra: str) -> str:
        args = ["campaign", "run", "supply_run", "--budget", "4", "--physics", "kinematic"]
        code, err = _finish(_run([*args, "--out", str(out), "--no-progress", *extra]))
        assert code == 0, err
        return " ".join(err.split())

    ref = tmp_path / "ref"
    campaign(ref, "--workers", "1")
    out = tmp_path / "run"
    shutil.copytree(ref, out)
    cases = (out / "cases.jsonl").read_bytes().split(b"\n")[:-1]
    cases[1] = b"\x00garbage" + cases[1][8:]  # line 2: not JSON
    (out / "cases.jsonl").write_bytes(b"\n".join(cases)[:-20])  # line 4: torn
    store = out / "episodes.jsonl"
    store.write_bytes(store.read_bytes()[:-30])  # line 4: torn
    err = campaign(out, "--workers", "1", "--resume")
    assert "episodes.jsonl line 4: corrupt record (incomplete last line" in err, err
    assert "cases.jsonl line 2: corrupt record (not a JSON object)" in err, err
    assert "cases.jsonl line 4: corrupt record (incomplete last line" in err, err
    assert (out / "cases.jsonl").read_bytes() == (ref / "cases.jsonl").read_bytes()
    keys = stored_keys(out)
    assert sorted(keys) == sorted(set(keys)) == sorted(stored_keys(ref))


def test_local_ray_started_by_a_killed_run_is_reaped(request, reference, tmp_path):
    if not request.config.getoption("--chaos-ray"):
        pytest.skip("starting Ray costs ~30 s: pytest tests/chaos --chaos-ray")
    pytest.importorskip("ray")
    out = tmp_path / "run"
    run = _run(b_args(out, "--backend", "ray"))
    assert hit(run, Fault("parent", "SIGKILL", 1, 0.05), out, timeout=300) is not None
    assert len(run.seen) > 3  # GCS, raylet, agents and workers were seen
    code, _ = _finish(run)  # none of them is left
    assert code == -9
    _check_store(out, reference)
    _resume_identical(out, reference)
