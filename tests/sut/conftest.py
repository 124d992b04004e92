"""Fixtures of the lockstep SUT tests: the reference clients and a config of short episodes."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest
from sut_helpers import CLIENTS, CPP_BUILD

from mjtestbed.kernel.config import EpisodeConfig, load_config
from mjtestbed.sut.remote import close_worker_suts


@pytest.fixture(scope="session")
def cpp_client() -> Path:
    """The C++ reference client, built with CMake if `make cpp` has not built it yet."""
    exe = CPP_BUILD / "sut_client"
    if not exe.is_file():
        assert shutil.which("cmake"), "cmake is needed to build bridge/clients/cpp"
        src = CLIENTS / "cpp"
        subprocess.run(["cmake", "-S", src, "-B", CPP_BUILD], check=True, capture_output=True)
        subprocess.run(["cmake", "--build", CPP_BUILD], check=True, capture_output=True)
    return exe


@pytest.fixture
def direct_config() -> EpisodeConfig:
    """The shipped supply run with the built-in ``direct`` SUT on the kinematic backend."""
    return load_config(None).override({"backend": "kinematic", "sut": "direct"})


@pytest.fixture(autouse=True)
def _close_links():
    """Each test ends the SUT links (and launched SUTs) it opened."""
    yield
    close_worker_suts()
