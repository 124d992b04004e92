"""Build the C++ core's mjtestbed_mirror with CMake (shared by the tests that run it)."""

from __future__ import annotations

import fcntl
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
CORE = REPO / "unreal_plugin" / "core"
BUILD = CORE / "build"
MIRROR = BUILD / "mjtestbed_mirror"


def build_mirror() -> Path:
    """The mjtestbed_mirror executable, built with CMake if it is missing or stale."""
    missing = [tool for tool in ("cmake", "g++") if shutil.which(tool) is None]
    if missing:
        pytest.skip(f"cannot build the C++ core: {', '.join(missing)} not on PATH")
    BUILD.mkdir(parents=True, exist_ok=True)
    with open(BUILD / ".mirror_build.lock", "w") as lock:  # pytest-xdist workers build it once
        fcntl.flock(lock, fcntl.LOCK_EX)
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
