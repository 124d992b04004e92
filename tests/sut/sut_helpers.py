"""Paths and command lines shared by the lockstep SUT tests."""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CLIENTS = ROOT / "bridge" / "clients"
PY_CLIENT = CLIENTS / "python" / "sut_client.py"
CPP_BUILD = CLIENTS / "cpp" / "build"
FAULTY = Path(__file__).with_name("faulty_sut.py")


def py_cmd(script: Path, *args: str) -> str:
    """A ``--sut-cmd`` running ``script`` with this interpreter."""
    return " ".join([sys.executable, str(script), *args, "{endpoint}"])


FAULTY = Path(__file__).with_name("faulty_sut.py")
