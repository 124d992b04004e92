"""``mjtestbed replay FILE.rrd``: verify a recording, then open it in the rerun viewer."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from mjtestbed.errors import ConfigError


def rerun_binary() -> str:
    """The ``rerun`` executable beside this Python (the venv's), else the one on PATH.

    Raises:
        ConfigError: none is found.
    """
    local = Path(sys.executable).with_name("rerun")
    if local.is_file():
        return str(local)
    found = shutil.which("rerun")
    if found is None:
        raise ConfigError("the rerun viewer is not installed (pip install rerun-sdk)")
    return found


def verify(path: Path) -> None:
    """Run ``rerun rrd verify`` on a file.

    Raises:
        ConfigError: missing file, or the file fails verification (the message quotes rerun).
    """
    if not path.is_file():
        raise ConfigError(f"recording {path} does not exist")
    proc = subprocess.run(
        [rerun_binary(), "rrd", "verify", str(path)], capture_output=True, text=True, check=False
    )
    if proc.returncode != 0:
        why = (proc.stderr or proc.stdout).strip().splitlines()
        raise ConfigError(f"recording {path} fails `rerun rrd verify`: {why[-1] if why else ''}")


def replay(
    path: Annotated[
        Path, typer.Argument(help="A .rrd recording (mjtestbed episode run --record).")
    ],
    check: Annotated[
        bool, typer.Option(help="Only verify the file and count its manifests; open no viewer.")
    ] = False,
) -> None:
    """Verify a recording and open it in the rerun viewer (``rerun FILE``)."""
    from mjtestbed.recording import read_manifests

    verify(path)
    n = len(read_manifests(path))
    Console(stderr=True).print(f"{path}: verified, {n} manifests on timeline 'tick'")
    if check:
        return
    # The viewer is a separate process: start it and return, like `rerun FILE` would.
    subprocess.Popen([rerun_binary(), str(path)], start_new_session=True)
