"""The output folder of a sweep: one writer at a time, and only the command whose output it holds.

:func:`output_folder` takes an advisory lock (``fcntl.flock``) on ``FOLDER/.mjtestbed.lock``
for as long as the command writes there. The kernel drops the lock when the process ends,
however it ends (``kill -9`` included), so a stale lock never blocks a rerun. The lock file also
names the command that wrote the folder (``experiment b``), so a different command pointed at it
is told what the folder holds rather than to ``--resume`` a run it cannot finish.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
from collections.abc import Iterator
from pathlib import Path

from mjtestbed.errors import ConfigError, ResourceError
from mjtestbed.runtime.resources import EXIT_LOCKED, prepare_output

LOCK_FILE = ".mjtestbed.lock"
"""The lock file in an output folder (JSON: ``holder``, the command; ``pid``, its process)."""


def _previous(folder: Path, text: str) -> str | None:
    """The command whose output ``folder`` holds: the lock file's, else results.json's."""
    with contextlib.suppress(ValueError, AttributeError):
        return str(json.loads(text)["holder"])
    with contextlib.suppress(OSError, ValueError, KeyError, TypeError):
        name = json.loads((folder / "results.json").read_text(encoding="utf-8"))["experiment"]
        return f"experiment {name}"
    return None


def _holds_output(folder: Path) -> bool:
    return any(p.name != LOCK_FILE for p in folder.iterdir())


@contextlib.contextmanager
def output_folder(folder: Path | str, holder: str, *, flag: str = "--out") -> Iterator[Path]:
    """Hold ``folder`` as the one output folder of ``holder`` while the block runs.

    Args:
        folder: the output folder (created if missing).
        holder: the command writing it, as a user would name it (``"experiment b"``).
        flag: the option that named the folder, for the messages.

    Yields:
        ``folder`` as a :class:`~pathlib.Path`.

    Raises:
        ResourceError: another process holds the folder (exit 75), or it cannot be written
            (exit 73/74).
        ConfigError: the folder holds the output of another command.
    """
    path = prepare_output(folder, flag=flag, folder=True)
    fd = os.open(path / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o644)
    with os.fdopen(fd, "r+", encoding="utf-8") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            other = ""
            with contextlib.suppress(ValueError, KeyError, TypeError):
                info = json.loads(f.read())
                other = f" ({info['holder']}, pid {info['pid']})"
            raise ResourceError(
                f"{flag} {path} is in use by another mjtestbed run{other}: wait for it to "
                f"finish, or choose another {flag}",
                EXIT_LOCKED,
            ) from None
        before = _previous(path, f.read())
        if before is not None and before != holder and _holds_output(path):
            raise ConfigError(
                f"{flag} {path} holds the output of {before}, not of {holder} (--resume "
                f"finishes only a run of the same command): choose another {flag}"
            )
        f.seek(0)
        f.truncate()
        f.write(json.dumps({"holder": holder, "pid": os.getpid()}) + "\n")
        f.flush()
        yield path  # the lock goes when the file closes, or when the process dies
