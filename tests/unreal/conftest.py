"""Shared fixtures of the C++ core tests: the CMake-built mjtestbed_mirror."""

from __future__ import annotations

import json
import selectors
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
CORE = REPO / "unreal_plugin" / "core"
BUILD = CORE / "build"
MIRROR = BUILD / "mjtestbed_mirror"


@pytest.fixture(scope="session")
def mirror_bin() -> Path:
    """The mjtestbed_mirror executable, built with CMake if it is missing or stale."""
    missing = [tool for tool in ("cmake", "g++") if shutil.which(tool) is None]
    if missing:
        pytest.skip(f"cannot build the C++ core: {', '.join(missing)} not on PATH")
    if not (BUILD / "CMakeCache.txt").exists():
        subprocess.run(
            ["cmake", "-S", str(CORE), "-B", str(BUILD)], check=True, capture_output=True
        )
    build = subprocess.run(
        ["cmake", "--build", str(BUILD), "--target", "mjtestbed_mirror", "-j2"],
        capture_output=True,
        text=True,
    )
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    assert MIRROR.exists()
    return MIRROR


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
