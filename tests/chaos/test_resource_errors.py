"""Resource faults as a user meets them: one line naming the resource and what to do, and an
exit status of its own (documented in the README's CLI reference)."""

from __future__ import annotations

import errno
import os
import resource
import socket
import subprocess
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest
from harness import b_args, cli_env, mjt_argv, read_only_folder

from mjtestbed.errors import ConfigError, ResourceError
from mjtestbed.runtime.resources import (
    EXIT_CANNOT_WRITE,
    EXIT_DISK_FULL,
    EXIT_PORT_IN_USE,
    EXIT_TOO_MANY_FILES,
    resource_error,
)


def _cli(args: list[str], *, preexec=None, timeout: float = 180) -> tuple[int, str]:
    proc = subprocess.run(
        mjt_argv(*args), env=cli_env(uuid.uuid4().hex), capture_output=True, text=True,
        timeout=timeout, preexec_fn=preexec, check=False,
    )  # fmt: skip
    return proc.returncode, proc.stderr


def _one_line(stderr: str) -> str:
    lines = [ln for ln in stderr.strip().splitlines() if ln.strip()]
    assert lines and lines[-1].startswith("error: "), stderr
    assert "Traceback" not in stderr, stderr
    return lines[-1]


@pytest.fixture
def read_only_dir(tmp_path) -> Iterator[Path]:
    """A read-only file system (tmpfs mounted ro) as root, else a folder without write bits."""
    with read_only_folder(tmp_path / "ro") as path:
        yield path


def test_read_only_out_is_one_line_exit_73(read_only_dir):
    code, err = _cli(b_args(read_only_dir / "run"))
    line = _one_line(err)
    assert code == EXIT_CANNOT_WRITE, err
    assert str(read_only_dir) in line and "choose a writable --out" in line, line


def test_too_many_open_files_is_one_line_exit_71(tmp_path):
    def low_limit() -> None:  # runs in the child
        resource.setrlimit(resource.RLIMIT_NOFILE, (11, 11))

    code, err = _cli(b_args(tmp_path / "run"), preexec=low_limit)
    line = _one_line(err)
    assert code == EXIT_TOO_MANY_FILES, err
    assert line.startswith("error: too many open files") and "(limit 11)" in line, line


def test_port_in_use_is_one_line_exit_69_naming_the_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        code, err = _cli(
            ["sil", "--physics", "kinematic", "--duration", "1", "--telemetry-port", str(port)]
        )
    line = _one_line(err)
    assert code == EXIT_PORT_IN_USE, err
    assert f"127.0.0.1:{port}" in line and "choose another port" in line, line


@pytest.mark.parametrize(
    ("code", "path", "exit_code", "words"),
    [
        (errno.ENOSPC, "/data/out", EXIT_DISK_FULL, "disk full under /data/out"),
        (errno.EDQUOT, None, EXIT_DISK_FULL, "disk full"),
        (errno.EMFILE, None, EXIT_TOO_MANY_FILES, "too many open files"),
        (errno.ENFILE, None, EXIT_TOO_MANY_FILES, "too many open files"),
        (errno.EADDRINUSE, None, EXIT_PORT_IN_USE, "port already in use"),
        (errno.EROFS, "/mnt/ro", EXIT_CANNOT_WRITE, "/mnt/ro is on a read-only file system"),
        (errno.EACCES, "/srv/x", EXIT_CANNOT_WRITE, "/srv/x is not writable"),
    ],
)
def test_os_errors_map_to_resource_errors(code, path, exit_code, words):
    err = resource_error(OSError(code, os.strerror(code)), path=path)
    assert isinstance(err, ResourceError) and err.exit_code == exit_code
    assert words in str(err)


def test_only_resource_faults_are_mapped():
    assert resource_error(OSError(errno.ENOENT, "No such file")) is None
    assert resource_error(ValueError("x")) is None
    # a permission error without a known output path may be a read: not taken for one
    assert resource_error(OSError(errno.EACCES, "Permission denied", "/etc/x")) is None
    try:  # the OSError behind a testbed error counts (a bind error raised `from None`)
        try:
            raise OSError(errno.EADDRINUSE, "Address already in use")
        except OSError:
            raise ConfigError("cannot bind UDP 127.0.0.1:3001") from None
    except ConfigError as exc:
        err = resource_error(exc)
    assert err is not None and "127.0.0.1:3001" in str(err)
