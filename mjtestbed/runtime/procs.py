"""Child processes that die with the testbed, however the testbed dies (``kill -9`` included).

Every process the testbed starts is tied to its parent by one of three mechanisms:

* **Parent-death signal** (Linux ``prctl(PR_SET_PDEATHSIG, SIGKILL)``): the kernel kills the
  child when the *thread* that started it exits, whatever ended it. :func:`die_with_parent` is
  the ``preexec_fn`` of every ``subprocess.Popen`` the testbed makes (SUT processes, the SIL
  physics runner, the rerun viewer); :func:`set_parent_death_signal` sets it from inside a
  process (pool workers, the forkserver).
* **Own process group** (``os.setpgrp``): a Ctrl-C at the terminal reaches the testbed only,
  which then stops its children in order instead of racing them.
* **Parent-liveness watch** (:func:`exit_with`): where the process whose death matters is not
  the kernel's parent, e.g. pool workers, which are children of multiprocessing's forkserver
  while the run belongs to the main process, a daemon thread waits on a ``pidfd`` of that
  process and ends this one when it exits.

The standard library does none of this (``multiprocessing``'s forkserver and workers outlive a
killed parent), and no maintained package covers it better than these few lines of ``prctl``;
psutil, used by the chaos tests, only observes processes. Limits: the parent-death signal
follows the starting *thread*, so start children from a thread that lives as long as they
should; on other platforms only the process group and the liveness watch apply.
"""

from __future__ import annotations

import ctypes
import os
import select
import signal
import sys
import threading
import time

_PR_SET_PDEATHSIG = 1
_LINUX = sys.platform.startswith("linux")
# Loaded once here: a preexec_fn runs between fork and exec, where loading a library is unsafe.
_LIBC = ctypes.CDLL(None, use_errno=True) if _LINUX else None
_POLL_S = 0.5  # the liveness watch's polling period where pidfd_open is missing


def set_parent_death_signal(sig: int = signal.SIGKILL) -> bool:
    """Ask the kernel to send ``sig`` to this process when its parent thread exits.

    Returns:
        True where the platform supports it (Linux), else False (nothing is set).
    """
    if _LIBC is None:
        return False
    return _LIBC.prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0


def die_with_parent() -> None:  # pragma: no cover - runs in the child between fork and exec
    """``preexec_fn`` for ``subprocess.Popen``: SIGKILL on parent death, own process group."""
    set_parent_death_signal(signal.SIGKILL)
    os.setpgrp()


def exit_with(pid: int, *, code: int = 1) -> threading.Thread | None:
    """End this process (``os._exit(code)``) as soon as process ``pid`` exits.

    A daemon thread waits on a ``pidfd`` of ``pid`` (Linux 5.3+; elsewhere it polls every
    0.5 s), so the watch costs nothing while the process lives and reacts within milliseconds.

    Args:
        pid: the process to outlive by no more than that (e.g. the main process of a run).
        code: this process's exit status when ``pid`` is gone.

    Returns:
        The watching thread, or None when ``pid`` is already gone (this process then exits).
    """
    if pid == os.getpid():
        raise ValueError("a process cannot watch itself")
    pidfd = None
    if hasattr(os, "pidfd_open"):
        try:
            pidfd = os.pidfd_open(pid)
        except ProcessLookupError:
            os._exit(code)
        except OSError:
            pidfd = None  # kernel without pidfd (ENOSYS) or not allowed: poll instead
    if pidfd is None and not _alive(pid):
        os._exit(code)

    def watch() -> None:
        if pidfd is not None:
            while True:
                readable, _, _ = select.select([pidfd], [], [])
                if readable:
                    break
        else:
            while _alive(pid):
                time.sleep(_POLL_S)
        os._exit(code)

    thread = threading.Thread(target=watch, name=f"exit-with-{pid}", daemon=True)
    thread.start()
    return thread


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def tie_to(main_pid: int) -> None:
    """Tie this process to its kernel parent (death signal) and to ``main_pid`` (watch).

    The initializer of every pool worker: it dies with the forkserver that forked it, and with
    the run's main process even when the forkserver somehow survives.
    """
    set_parent_death_signal(signal.SIGKILL)
    exit_with(main_pid)


class Reaper:
    """A guard process that kills given processes (and their descendants) when this one dies.

    For processes the testbed starts but cannot tie with a death signal, such as a local Ray
    instance (``ray.init`` starts its GCS, raylet and agents itself; its agents outlive a killed
    driver by a minute or more). The guard runs ``python -m mjtestbed.runtime.procs`` in its own
    session, waits on this process, and on its death kills every listed process still alive with
    the same start time (no pid-reuse accidents), then exits. :meth:`close` ends the guard once the
    processes were stopped the normal way.

    Args:
        pids: the processes to kill should this process die.
    """

    def __init__(self, pids: list[int]) -> None:
        import subprocess

        import psutil

        marks = []
        for pid in pids:
            try:
                marks.append(f"{pid}:{psutil.Process(pid).create_time()!r}")
            except psutil.Error:
                continue
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "mjtestbed.runtime.procs", str(os.getpid()), *marks],
            stdin=subprocess.DEVNULL,
            start_new_session=True,  # it must outlive this process, briefly
        )

    def close(self) -> None:
        """Stop the guard (the guarded processes were stopped normally)."""
        if self._proc.poll() is None:
            self._proc.kill()
        self._proc.wait()


def _reap(main_pid: int, marks: list[str]) -> None:
    import psutil

    try:
        pidfd = os.pidfd_open(main_pid)
    except ProcessLookupError:
        pidfd = None
    except (AttributeError, OSError):
        pidfd = -1
    if pidfd is not None and pidfd >= 0:
        select.select([pidfd], [], [])
    elif pidfd == -1:
        while _alive(main_pid):
            time.sleep(_POLL_S)
    doomed: list[psutil.Process] = []
    for mark in marks:
        pid, _, created = mark.partition(":")
        try:
            proc = psutil.Process(int(pid))
            if abs(proc.create_time() - float(created)) > 1e-3:
                continue  # the pid was reused by another process
            doomed += [proc, *proc.children(recursive=True)]
        except psutil.Error:
            continue
    for proc in doomed:
        try:
            proc.kill()
        except psutil.Error:
            continue
    psutil.wait_procs(doomed, timeout=5)


if __name__ == "__main__":  # the Reaper's guard process
    _reap(int(sys.argv[1]), sys.argv[2:])
