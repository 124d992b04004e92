"""Fault injection around the real ``mjtestbed`` CLI: start a run, hit it, check what is left.

A run's processes are found two ways, so none escapes the check: the CLI's descendants are
walked with psutil every few milliseconds while it runs (an orphan is re-parented to init, so a
walk after the fault would miss it), and every process is searched for the run's marker
environment variable (``MJTESTBED_CHAOS_RUN``, inherited by everything the run starts). Shared
by the chaos tests and ``benchmarks/chaos.py``.
"""

from __future__ import annotations

import contextlib
import json
import os
import random
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import psutil

ROOT = Path(__file__).resolve().parents[2]
CHAOS_B = Path(__file__).with_name("chaos_b.toml")
SUT_CLIENT = ROOT / "bridge" / "clients" / "python" / "sut_client.py"
MARKER = "MJTESTBED_CHAOS_RUN"
SIGNALS = {"SIGKILL": signal.SIGKILL, "SIGTERM": signal.SIGTERM, "SIGINT": signal.SIGINT}
# Files whose bytes must match an uninterrupted run (manifest.json holds wall times and flags).
RESULT_FILES = ("results.json", "tables.md", "episodes.csv", "conditions.csv")
CPU = {"runs": 0, "cpu_s": 0.0}
"""CPU seconds used by the processes of every :class:`Run` of this interpreter (sampled)."""


@contextlib.contextmanager
def read_only_folder(path: Path) -> Iterator[Path]:
    """``path`` made read-only for this process: a read-only tmpfs mounted there as root, else
    a folder without write bits (skips where neither stops a write: root without ``mount``)."""
    import pytest

    path.mkdir(parents=True, exist_ok=True)
    mounted = os.geteuid() == 0 and (
        subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=64k", "tmpfs", str(path)],
                       capture_output=True, check=False).returncode == 0
    )  # fmt: skip
    if not mounted:
        if os.geteuid() == 0:
            pytest.skip("root without mount: permission bits do not stop root")
        path.chmod(0o555)
    try:
        yield path
    finally:
        if mounted:
            subprocess.run(["umount", "-l", str(path)], check=False)
        else:
            path.chmod(0o755)


def cli_env(marker: str) -> dict[str, str]:
    """The environment of a CLI run: headless MuJoCo, the repo importable, the run's marker."""
    env = dict(os.environ, MUJOCO_GL="disable", PYTHONUNBUFFERED="1")
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    env[MARKER] = marker
    return env


def mjt_argv(*args: str) -> list[str]:
    """``python -m mjtestbed ARGS`` with this interpreter."""
    return [sys.executable, "-m", "mjtestbed", *args]


def b_args(out: Path, *extra: str, workers: int = 2, config: Path = CHAOS_B) -> list[str]:
    """Arguments of a small kinematic Experiment B into ``out``."""
    return [
        "experiment", "b", "--config", str(config), "--workers", str(workers),
        "--out", str(out), "--no-progress", *extra,
    ]  # fmt: skip


@dataclass
class Proc:
    """One process seen in a run: pid, start time and command line."""

    pid: int
    created: float
    cmd: str
    ppid: int
    cpu_s: float = 0.0

    def alive(self) -> bool:
        """Still running (not a zombie) and the same process (pid not reused)."""
        try:
            p = psutil.Process(self.pid)
            return p.create_time() == self.created and p.status() != psutil.STATUS_ZOMBIE
        except psutil.Error:
            return False


@dataclass
class Run:
    """A CLI process under observation.

    Args:
        argv: the command line.
        env: its environment (see :func:`cli_env`); its marker names the run.
    """

    argv: list[str]
    env: dict[str, str]
    seen: dict[tuple[int, float], Proc] = field(default_factory=dict)

    def start(self) -> Run:
        """Start the CLI and the tree watcher."""
        self.proc = subprocess.Popen(
            self.argv, env=self.env, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
            text=True, start_new_session=True,
        )  # fmt: skip
        self._root = psutil.Process(self.proc.pid)
        self._record(self._root)
        self._stop = threading.Event()
        self._watcher = threading.Thread(target=self._watch, daemon=True)
        self._watcher.start()
        return self

    def _record(self, p: psutil.Process) -> None:
        try:
            key = (p.pid, p.create_time())
            cmd = " ".join(p.cmdline())  # read every time: a fork shows its parent's until exec
            if key not in self.seen:
                self.seen[key] = Proc(p.pid, key[1], cmd, p.ppid())
            self.seen[key].cmd = cmd
            t = p.cpu_times()
            self.seen[key].cpu_s = max(self.seen[key].cpu_s, t.user + t.system)
        except psutil.Error:
            pass

    def _watch(self) -> None:
        while not self._stop.is_set():
            try:
                self._record(self._root)
                for child in self._root.children(recursive=True):
                    self._record(child)
            except psutil.Error:
                pass
            time.sleep(0.02)

    def processes(self, contains: str) -> list[Proc]:
        """Live processes of the run whose command line contains ``contains``."""
        return [p for p in list(self.seen.values()) if contains in p.cmd and p.alive()]

    def workers(self) -> list[Proc]:
        """Live pool workers (forked by the forkserver, which is the CLI's child)."""
        fs = {p.pid for p in self.processes("multiprocessing.forkserver") if p.ppid == self.pid}
        return [p for p in self.processes("multiprocessing.forkserver") if p.ppid in fs]

    def sut_processes(self) -> list[Proc]:
        """Live SUT processes (the reference Python client; the CLI's own command line names
        it in ``--sut-cmd``, so the match is on the program run, not a substring)."""
        return [
            p for p in self.processes(SUT_CLIENT.name)
            if p.pid != self.pid and p.cmd.split(" ")[1:2] == [str(SUT_CLIENT)]
        ]  # fmt: skip

    @property
    def pid(self) -> int:
        """The CLI's pid."""
        return self.proc.pid

    def wait(self, timeout: float = 240) -> tuple[int, str, str]:
        """Wait for the CLI; return its exit status, stdout and stderr."""
        try:
            out, err = self.proc.communicate(timeout=timeout)
        finally:
            self._stop.set()
            self._watcher.join()
            CPU["runs"] += 1
            CPU["cpu_s"] += sum(p.cpu_s for p in self.seen.values())
        return self.proc.returncode, out, err

    def leftovers(self, grace_s: float = 10.0) -> list[Proc]:
        """Processes of the run still alive ``grace_s`` after the CLI ended (should be none).

        Both the processes seen in the tree and any carrying the run's marker count.
        """
        marker = self.env[MARKER]
        deadline = time.monotonic() + grace_s
        while True:
            left = [p for p in self.seen.values() if p.alive()]
            for p in psutil.process_iter(["pid", "create_time", "status"]):
                try:
                    if p.info["status"] == psutil.STATUS_ZOMBIE:
                        continue
                    if p.environ().get(MARKER) == marker:
                        key = (p.pid, p.info["create_time"])
                        if key not in self.seen:
                            self._record(p)
                        if self.seen.get(key) and self.seen[key] not in left:
                            left.append(self.seen[key])
                except psutil.Error:
                    continue
            if not left or time.monotonic() > deadline:
                return left
            time.sleep(0.1)


def kill_leftovers(procs: list[Proc]) -> None:
    """Clean up after a failed orphan check (so one failure does not poison the machine)."""
    for p in procs:
        if p.alive():
            try:
                os.kill(p.pid, signal.SIGKILL)
            except OSError:
                pass


def count_lines(path: Path) -> int:
    """Complete lines of a file (0 if absent)."""
    try:
        return path.read_bytes().count(b"\n")
    except FileNotFoundError:
        return 0


def wait_for(predicate, timeout: float, run: Run | None = None) -> bool:
    """Poll ``predicate`` until true; False on timeout or when ``run`` ended first."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        if run is not None and run.proc.poll() is not None:
            return predicate()
        time.sleep(0.01)
    return False


def stored_keys(out: Path) -> list[str]:
    """Episode keys of ``out/episodes.jsonl`` in file order (complete, parseable lines)."""
    keys = []
    path = out / "episodes.jsonl"
    if not path.is_file():
        return keys
    for line in path.read_bytes().split(b"\n"):
        try:
            keys.append(json.loads(line)["key"])
        except (ValueError, KeyError, TypeError):
            continue
    return keys


def results_by_key(out: Path) -> dict[str, dict]:
    """``{key: result}`` of every parseable record in ``out/episodes.jsonl``."""
    got = {}
    for line in (out / "episodes.jsonl").read_bytes().split(b"\n"):
        try:
            rec = json.loads(line)
            got[rec["key"]] = rec["result"]
        except (ValueError, KeyError, TypeError):
            continue
    return got


def same_outputs(out: Path, reference: Path, files: tuple[str, ...] = RESULT_FILES) -> list[str]:
    """Names of the result files whose bytes differ from the reference run's."""
    return [f for f in files if (out / f).read_bytes() != (reference / f).read_bytes()]


@dataclass(frozen=True)
class Fault:
    """One scheduled fault: whom to hit, with what, and when.

    Attributes:
        target: ``parent``, ``worker``, ``forkserver`` or ``sut``.
        sig: ``SIGKILL``, ``SIGTERM`` or ``SIGINT``.
        after: hit once this many episodes are on disk.
        delay_s: and this long after that.
    """

    target: str
    sig: str
    after: int
    delay_s: float

    def label(self) -> str:
        """Short description for reports and test ids."""
        return f"{self.sig} {self.target} after {self.after} (+{self.delay_s * 1000:.0f} ms)"


def schedule(seed: int, n: int, targets: tuple[str, ...], max_after: int) -> list[Fault]:
    """``n`` faults drawn from ``random.Random(seed)`` (the same seed, the same schedule)."""
    rng = random.Random(seed)
    return [
        Fault(
            target=rng.choice(targets),
            sig=rng.choice(sorted(SIGNALS)),
            after=rng.randint(1, max_after),
            delay_s=round(rng.uniform(0.0, 0.3), 3),
        )
        for _ in range(n)
    ]


def hit(run: Run, fault: Fault, out: Path, timeout: float = 120) -> str | None:
    """Deliver ``fault`` to ``run``; the pid hit's description, or None if the run ended first."""
    store = out / "episodes.jsonl"
    if not wait_for(lambda: count_lines(store) >= fault.after, timeout, run):
        return None
    time.sleep(fault.delay_s)
    if run.proc.poll() is not None:
        return None
    if fault.target == "parent":
        victims = [run.pid]
    elif fault.target == "worker":
        victims = [p.pid for p in run.workers()[:1]]
    elif fault.target == "forkserver":
        victims = [p.pid for p in run.processes("multiprocessing.forkserver") if p.ppid == run.pid][
            :1
        ]
    elif fault.target == "sut":
        victims = [p.pid for p in run.sut_processes()][:1]
    else:
        raise ValueError(fault.target)
    if not victims:
        return None
    try:
        os.kill(victims[0], SIGNALS[fault.sig])
    except ProcessLookupError:
        return None
    return f"{fault.target} pid {victims[0]}"
