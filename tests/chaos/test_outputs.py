"""Output paths as a user meets them: every output flag to a path that cannot be written is one
line and exit 73; Ctrl-C of a recorded episode leaves a recording marked incomplete; one writer
at a time in an experiment's output folder, and only the command whose output it holds."""

from __future__ import annotations

import json
import signal
import subprocess
import time
import uuid

import pytest
from harness import CHAOS_B, b_args, cli_env, mjt_argv, read_only_folder

from mjtestbed.runtime.resources import EXIT_CANNOT_WRITE, EXIT_INVALID, EXIT_LOCKED

# Every output flag of the CLI: (command line with {path}, the flag, the path's last part).
OUTPUT_FLAGS = [
    ("episode run --physics kinematic --record {path}", "--record", "e.rrd"),
    ("episode run --physics kinematic --json-out {path}", "--json-out", "e.json"),
    ("terrain generate --preset small_test --out {path}", "--out", "t.png"),
    ("terrain analyze --preset small_test --out {path}", "--out", "terrain"),
    ("scene export --preset small_test --out {path}", "--out", "scene"),
    ("twin missing.rrd --out {path}", "--out", "twin"),
    ("icd export {path}", "OUT_DIR", "schemas"),
    ("icd examples {path}", "OUT_DIR", "examples"),
    ("vehicle characterize --out {path}", "--out", "limits.json"),
    ("vehicle characterize --out {path}", "--out", "table"),
    ("listen --count 1 --duration 1 --log-arrivals {path}", "--log-arrivals", "arrivals.txt"),
    (f"experiment b --config {CHAOS_B} --no-progress --out {{path}}", "--out", "b"),
    ("campaign run supply_run --budget 2 --no-progress --out {path}", "--out", "campaign"),
    ("validate consistency --runs 1 --no-progress --out {path}", "--out", "validate"),
    ("validate twin --runs 1 --no-progress --out {path}", "--out", "validate_twin"),
    ("export ros2bag missing.rrd --out {path}", "--out", "bag"),
]
BLOCKERS = ("read-only", "file-parent")
READ_ONLY_CASES = (0, 1, 2, 11, 15)
"""Flags also run into a read-only folder (the rest share their code path: prepare_output)."""
CASES = [(i, "file-parent") for i in range(len(OUTPUT_FLAGS))]
CASES += [(i, "read-only") for i in READ_ONLY_CASES]


@pytest.fixture(scope="module")
def unwritable_runs(tmp_path_factory):
    """Every output flag under a file, some into a read-only folder, run at once (2 s each)."""
    base = tmp_path_factory.mktemp("outputs")
    (base / "a_file").write_text("not a folder\n")
    with read_only_folder(base / "ro") as ro:
        procs = {}
        for i, blocker in CASES:
            line, _flag, name = OUTPUT_FLAGS[i]
            parent = ro if blocker == "read-only" else base / "a_file"
            args = line.format(path=parent / name).split()
            procs[i, blocker] = subprocess.Popen(
                mjt_argv(*args), env=cli_env(uuid.uuid4().hex), cwd=base, text=True,
                stdout=subprocess.PIPE, stderr=subprocess.PIPE,
            )  # fmt: skip
        yield {key: (p.wait(timeout=240), p.communicate()[1]) for key, p in procs.items()}


@pytest.mark.parametrize(
    ("case", "blocker"),
    CASES,
    ids=[f"{OUTPUT_FLAGS[i][0].split(' --')[0]}-{OUTPUT_FLAGS[i][2]}-{b}" for i, b in CASES],
)
def test_every_output_flag_to_an_unwritable_path_is_one_line_exit_73(
    unwritable_runs, case, blocker
):
    code, err = unwritable_runs[case, blocker]
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert "Traceback" not in err, err
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert code == EXIT_CANNOT_WRITE, err
    flag = OUTPUT_FLAGS[case][1]
    if blocker == "read-only":
        assert "read-only file system" in lines[0] and f"choose a writable {flag}" in lines[0]
    else:
        assert "a_file is a file, not a folder" in lines[0], lines[0]
        assert lines[0].startswith(f"error: {flag} "), lines[0]


# A supply run that crawls (1 cm/s), so that it is still running when Ctrl-C comes.
CRAWL = [
    "--set", "mission.max_ticks=1000000", "--set", "vehicle.max_speed_mps=0.01",
    "--set", "vehicle.immobilised_speed_mps=0.001",
]  # fmt: skip


def _sigint_default() -> None:  # in the child: a shell's background job ignores SIGINT
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_of_a_recorded_episode_says_so_and_replay_check_calls_it_incomplete(tmp_path):
    rrd = tmp_path / "episode.rrd"
    args = ["episode", "run", "--physics", "kinematic", "--record", str(rrd), "--progress", *CRAWL]
    proc = subprocess.Popen(
        mjt_argv(*args), env=cli_env(uuid.uuid4().hex), stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True, preexec_fn=_sigint_default,
    )  # fmt: skip
    first = proc.stderr.readline()  # the progress line, 2 s into the episode
    assert first.startswith("episode: tick "), first
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err, err
    line = err.strip().splitlines()[-1]
    assert line.startswith("interrupted: the episode stopped after tick "), line
    assert f"the recording {rrd} is kept and marked incomplete" in line, line
    stopped = int(line.split("after tick ")[1].split(";")[0])

    check = subprocess.run(
        mjt_argv("replay", str(rrd), "--check"), env=cli_env(uuid.uuid4().hex),
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert check.returncode == EXIT_INVALID, check.stderr
    msg = check.stderr.strip().splitlines()[-1]
    assert msg.startswith(f"error: recording {rrd} is incomplete: ended at tick "), msg
    ended = int(msg.split("ended at tick ")[1].split()[0])
    assert stopped <= ended <= stopped + 1, (stopped, ended)  # the tick that was being logged


def test_a_finished_recording_passes_replay_check(tmp_path):
    rrd = tmp_path / "episode.rrd"
    env = cli_env(uuid.uuid4().hex)
    run = subprocess.run(
        mjt_argv("episode", "run", "--physics", "kinematic", "--seed", "3", "--record", str(rrd)),
        env=env, capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    check = subprocess.run(
        mjt_argv("replay", str(rrd), "--check"), env=env, capture_output=True, text=True,
        timeout=120, check=False,
    )  # fmt: skip
    assert check.returncode == 0, check.stderr
    assert check.stderr.strip().endswith("manifests on timeline 'tick'"), check.stderr


def test_two_writers_of_one_output_folder_the_second_is_refused_in_one_line(tmp_path):
    out = tmp_path / "b"
    env = cli_env(uuid.uuid4().hex)
    first = subprocess.Popen(
        mjt_argv(*b_args(out, workers=1)), env=env, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    lock = out / ".mjtestbed.lock"
    deadline = time.monotonic() + 60
    while not (lock.is_file() and lock.read_text().strip()) and time.monotonic() < deadline:
        time.sleep(0.05)
    second = subprocess.run(
        mjt_argv(*b_args(out, workers=1)), env=env, capture_output=True, text=True, timeout=120,
        check=False,
    )  # fmt: skip
    _, first_err = first.communicate(timeout=240)
    assert first.returncode == 0, first_err
    assert second.returncode == EXIT_LOCKED, second.stderr
    lines = second.stderr.strip().splitlines()
    assert len(lines) == 1, second.stderr
    assert lines[0].startswith(f"error: --out {out} is in use by another mjtestbed run "), lines
    assert f"(experiment b, pid {first.pid})" in lines[0], lines[0]
    keys = [json.loads(ln)["key"] for ln in (out / "episodes.jsonl").read_text().splitlines()]
    assert len(keys) == len(set(keys)) == 8, keys  # chaos_b.toml: 4 runs x 2 conditions


def test_the_lock_dies_with_its_process_and_the_hint_follows_what_the_folder_holds(tmp_path):
    out = tmp_path / "b"
    env = cli_env(uuid.uuid4().hex)
    killed = subprocess.Popen(mjt_argv(*b_args(out, workers=1)), env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    store = out / "episodes.jsonl"
    deadline = time.monotonic() + 60
    while not store.is_file() and time.monotonic() < deadline:
        time.sleep(0.05)
    killed.kill()
    killed.wait(timeout=30)

    def cli(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run(mjt_argv(*args), env=env, capture_output=True, text=True,
                              timeout=240, check=False)  # fmt: skip

    # Another experiment: told what the folder holds, not to --resume.
    other = cli("experiment", "a", "--runs", "2", "--no-progress", "--out", str(out))
    assert other.returncode == EXIT_INVALID, other.stderr
    line = other.stderr.strip().splitlines()[-1]
    assert line == (
        f"error: --out {out} holds the output of experiment b, not of experiment a "
        "(--resume finishes only a run of the same command): choose another --out"
    ), line
    # The same experiment: the lock of the killed run is gone, and --resume finishes it.
    again = cli(*b_args(out, "--resume", workers=1))
    assert again.returncode == 0, again.stderr
    assert (out / "tables.md").is_file()
