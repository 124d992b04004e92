"""Shared fixtures of the C++ core tests: the CMake-built mjtestbed_mirror."""

from __future__ import annotations

import json
import selectors
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from mirror_build import build_mirror


@pytest.fixture(scope="session")
def mirror_bin() -> Path:
    """The mjtestbed_mirror executable, built with CMake if it is missing or stale."""
    return build_mirror()


@pytest.fixture
def start_mirror(mirror_bin: Path):
    """Start ``mjtestbed_mirror --port 0 ARGS...``; returns ``(process, port)``; stops it after."""
    procs: list[subprocess.Popen[str]] = []

    def start(*args: str) -> tuple[subprocess.Popen[str], int]:
        proc = subprocess.Popen(
            [str(mirror_bin), "--port", "0", *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        procs.append(proc)
        sel = selectors.DefaultSelector()
        sel.register(proc.stderr, selectors.EVENT_READ)  # type: ignore[arg-type]
        assert sel.select(timeout=10.0), "mjtestbed_mirror did not report its port"
        line = proc.stderr.readline()  # type: ignore[union-attr]
        sel.close()
        return proc, int(json.loads(line)["listening"]["port"])

    yield start
    for proc in procs:
        if proc.poll() is None:
            proc.kill()
        proc.communicate()
