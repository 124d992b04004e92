"""The mechanisms of mjtestbed.runtime.procs one by one, with real processes killed by SIGKILL."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import psutil

from mjtestbed.runtime.procs import Reaper, exit_with

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
ENV = dict(
    os.environ, PYTHONPATH=os.pathsep.join(filter(None, [ROOT, os.environ.get("PYTHONPATH")]))
)


def _gone(pid: int, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            if psutil.Process(pid).status() == psutil.STATUS_ZOMBIE:
                return True
        except psutil.NoSuchProcess:
            return True
        time.sleep(0.02)
    return False


def _parent(code: str) -> tuple[subprocess.Popen, int]:
    """A Python parent running ``code``, which prints a child's pid; returns (parent, child)."""
    parent = subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, env=ENV
    )
    child = int(parent.stdout.readline())
    parent.stdout.close()
    return parent, child


def test_a_child_started_with_die_with_parent_dies_with_a_killed_parent():
    parent, child = _parent(
        "import subprocess, time\n"
        "from mjtestbed.runtime.procs import die_with_parent\n"
        "p = subprocess.Popen(['sleep', '60'], preexec_fn=die_with_parent)\n"
        "print(p.pid, flush=True); time.sleep(60)\n"
    )
    assert os.getpgid(child) == child  # its own process group: a terminal Ctrl-C skips it
    parent.kill()
    parent.wait()
    assert _gone(child), "the child outlived its parent"


def test_exit_with_ends_a_process_when_the_watched_one_dies():
    watched = subprocess.Popen(["sleep", "60"])
    watcher = subprocess.Popen(
        [sys.executable, "-c",
         "import time; from mjtestbed.runtime.procs import exit_with; "
         f"exit_with({watched.pid}, code=7); "
         "print('armed', flush=True); time.sleep(60)"],
        stdout=subprocess.PIPE, text=True, env=ENV,
    )  # fmt: skip
    assert watcher.stdout.readline().strip() == "armed"
    watched.kill()
    watched.wait()
    assert watcher.wait(10) == 7
    watcher.stdout.close()


def test_exit_with_refuses_itself():
    try:
        exit_with(os.getpid())
    except ValueError:
        return
    raise AssertionError("watching itself must be refused")


def test_reaper_kills_what_it_guards_when_its_owner_is_killed_and_not_after_close():
    parent, child = _parent(
        "import subprocess, time\n"
        "from mjtestbed.runtime.procs import Reaper\n"
        "p = subprocess.Popen(['sleep', '60'], start_new_session=True)  # not tied to us\n"
        "r = Reaper([p.pid]); time.sleep(0.5)\n"
        "print(p.pid, flush=True); time.sleep(60)\n"
    )
    os.kill(parent.pid, signal.SIGKILL)
    parent.wait()
    assert _gone(child), "the guarded process outlived its owner"
    # closed normally: the guard goes, the guarded process is left to its owner
    sleeper = subprocess.Popen(["sleep", "60"])
    try:
        reaper = Reaper([sleeper.pid])
        reaper.close()
        time.sleep(0.3)
        assert sleeper.poll() is None
    finally:
        sleeper.kill()
        sleeper.wait()
