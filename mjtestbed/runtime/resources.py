"""Resource faults (disk full, too many open files, port in use, read-only output) as one line.

:func:`resource_error` turns the ``OSError`` (or ``zmq.ZMQError``) behind a failure into a
:class:`~mjtestbed.errors.ResourceError` that names the resource and what to do, with an exit
status of its own, so scripts and schedulers can tell a full disk from a bad config. The exit
statuses follow BSD ``sysexits.h``; docs/reliability.md lists them.
"""

from __future__ import annotations

import errno
import os
import resource
from pathlib import Path

from mjtestbed.errors import ResourceError

EXIT_OK = 0
EXIT_INTERNAL = 1  # an unexpected error (a traceback): a bug to report
EXIT_INVALID = 2  # bad input: config, flag, file (the message names the field and the rule)
EXIT_FINISHED_WITH_ERRORS = 3  # a sweep finished, but some episodes are ERROR rows
EXIT_SUT_FAULT = 4  # --fail-on-fault: an episode ended SUT_FAULT
EXIT_PORT_IN_USE = 69  # EX_UNAVAILABLE
EXIT_WORKER_DIED = 70  # EX_SOFTWARE
EXIT_TOO_MANY_FILES = 71  # EX_OSERR
EXIT_CANNOT_WRITE = 73  # EX_CANTCREAT
EXIT_DISK_FULL = 74  # EX_IOERR
EXIT_LOCKED = 75  # EX_TEMPFAIL: another run holds the output folder; try again later
EXIT_INTERRUPTED = 130  # SIGINT (Ctrl-C): 128 + 2
EXIT_TERMINATED = 143  # SIGTERM: 128 + 15

EXIT_CODES: dict[int, str] = {
    EXIT_OK: "success",
    EXIT_INTERNAL: "unexpected internal error (a traceback; please report it)",
    EXIT_INVALID: "invalid input: a config value, flag or file breaks a rule (named)",
    EXIT_FINISHED_WITH_ERRORS: (
        "a sweep finished with ERROR rows (their tracebacks are in the run's errors.log; "
        "--resume --retry-errors reruns them)"
    ),
    EXIT_SUT_FAULT: "--fail-on-fault: an episode ended SUT_FAULT (the reason is in the summary)",
    EXIT_PORT_IN_USE: "a port is already in use",
    EXIT_WORKER_DIED: "a worker process died; finished episodes are kept (--resume)",
    EXIT_TOO_MANY_FILES: "too many open files",
    EXIT_CANNOT_WRITE: "the output folder cannot be written (read-only or no permission)",
    EXIT_DISK_FULL: "the disk (or quota) is full; finished episodes are kept (--resume)",
    EXIT_LOCKED: "another run is writing the output folder (wait, or choose another --out)",
    EXIT_INTERRUPTED: "interrupted (SIGINT); finished episodes are kept (--resume)",
    EXIT_TERMINATED: "terminated (SIGTERM); finished episodes are kept (--resume)",
}
"""Every exit status of the ``mjtestbed`` command and its meaning."""

_DISK_FULL = {errno.ENOSPC, errno.EDQUOT}
_TOO_MANY_FILES = {errno.EMFILE, errno.ENFILE}
_CANNOT_WRITE = {errno.EROFS, errno.EACCES, errno.EPERM}


def os_error_of(exc: BaseException) -> OSError | Exception | None:
    """The OS-level error behind ``exc``: itself, its cause or its context (or None).

    ``zmq.ZMQError`` counts too (it carries an ``errno`` but is not an ``OSError``).
    """
    seen: set[int] = set()
    stack: list[BaseException | None] = [exc]
    while stack:
        e = stack.pop(0)
        if e is None or id(e) in seen:
            continue
        seen.add(id(e))
        if isinstance(e, OSError) or (
            type(e).__name__ == "ZMQError" and isinstance(getattr(e, "errno", None), int)
        ):
            return e  # type: ignore[return-value]
        stack += [e.__cause__, e.__context__]
    return None


def resource_error(
    exc: BaseException,
    *,
    path: Path | str | None = None,
    what: str | None = None,
    flag: str = "--out",
) -> ResourceError | None:
    """The :class:`ResourceError` for a resource fault behind ``exc``, else None.

    Args:
        exc: the failure (an ``OSError``, or an error raised while handling one).
        path: the file or folder being written, when known (named in the message; without it
            a permission error is not taken for an unwritable output).
        what: what was being done, for the message (``"writing the episode store"``).
        flag: the option that named the path (the message asks for another one).
    """
    os_exc = os_error_of(exc)
    if os_exc is None:
        return None
    code = getattr(os_exc, "errno", None)
    where = path if path is not None else getattr(os_exc, "filename", None)
    doing = f" while {what}" if what else ""
    if code in _DISK_FULL:
        place = f" under {where}" if where else ""
        return ResourceError(
            f"disk full{place}{doing} ({errno.errorcode[code]}): free space there or choose "
            f"another {flag}, then rerun the same command with --resume (finished episodes are "
            "kept)",
            EXIT_DISK_FULL,
        )
    if code in _TOO_MANY_FILES:
        soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
        if hard == resource.RLIM_INFINITY or hard > soft:
            target = 4096 if hard == resource.RLIM_INFINITY else min(max(4096, soft * 2), hard)
            fix = f"raise it with `ulimit -n {target}`"
        else:
            fix = f"ask for a hard limit above {hard} (`ulimit -Hn`)"
        return ResourceError(
            f"too many open files{doing} (limit {soft}): {fix}, or run with fewer --workers",
            EXIT_TOO_MANY_FILES,
        )
    if code == errno.EADDRINUSE:
        return ResourceError(
            f"port already in use: {exc}; stop the program holding it or choose another port "
            "(0 picks a free one)",
            EXIT_PORT_IN_USE,
        )
    # EACCES/EPERM also come from reads: only a caller that was writing ``path`` says so.
    if (code == errno.EROFS and where is not None) or (code in _CANNOT_WRITE and path is not None):
        reason = "is on a read-only file system" if code == errno.EROFS else "is not writable"
        return ResourceError(
            f"{where} {reason}{doing}: choose a writable {flag}", EXIT_CANNOT_WRITE
        )
    return None


def prepare_output(path: Path | str, *, flag: str, folder: bool = False) -> Path:
    """Make ``path`` ready to be written, or say in one line why it cannot be.

    Creates the folder (``folder=True``) or the file's parent folders, and proves a file can be
    written there. Every output flag of the command line goes through here.

    Args:
        path: the output file, or the output folder with ``folder=True``.
        flag: the option that named it (``"--record"``), for the message.
        folder: ``path`` is a folder to write files in (else a file to write).

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        ResourceError: a parent (or the folder itself) is a file, the path is a folder where a
            file was asked for, a read-only file system, no permission, disk full (exit 73/74).
    """
    target = Path(path)
    where = target if folder else target.parent
    if not folder and target.is_dir():
        raise ResourceError(f"{flag} {target} is a folder: give a file path", EXIT_CANNOT_WRITE)
    try:
        where.mkdir(parents=True, exist_ok=True)
        probe = where / f".write-probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except (FileExistsError, NotADirectoryError):
        blocker = next(p for p in (where, *where.parents) if p.exists() and not p.is_dir())
        raise ResourceError(
            f"{flag} {target}: {blocker} is a file, not a folder: choose another {flag}",
            EXIT_CANNOT_WRITE,
        ) from None
    except OSError as exc:
        doing = "preparing the output folder" if folder else f"creating {target.name}"
        err = resource_error(exc, path=where, what=doing, flag=flag)
        if err is None:
            raise
        raise err from None
    return target


def check_writable_dir(path: Path | str) -> None:
    """Create the output folder ``path`` if needed and prove a file can be written in it.

    Raises:
        ResourceError: see :func:`prepare_output` (``--out``).
    """
    prepare_output(path, flag="--out", folder=True)
