"""``mjtestbed replay FILE.rrd``: verify a recording, then open it in the rerun viewer."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from mjtestbed.errors import ConfigError
from mjtestbed.procs import die_with_parent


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


RRD_MAGIC = b"RRF"
"""How every rerun ``.rrd`` file starts (``RRF2`` in rerun 0.41, earlier ``RRF0``/``RRF1``)."""

_VERIFIED = re.compile(r"(\d+) files? verified")


def verify(path: Path) -> None:
    """Check that a file is a rerun recording and run ``rerun rrd verify`` on it.

    ``rerun rrd verify`` exits 0 on some files that are not recordings ("0 files verified"),
    so its exit code alone is not trusted: the file must start with the RRD header and rerun
    must report at least one verified file.

    Raises:
        ConfigError: missing file, not an RRD file, or the file fails verification (the
            message quotes rerun).
    """
    if not path.is_file():
        raise ConfigError(f"recording {path} does not exist")
    with path.open("rb") as f:
        head = f.read(len(RRD_MAGIC) + 1)
    if not head.startswith(RRD_MAGIC):
        raise ConfigError(
            f"recording {path} is not a rerun .rrd file (it does not start with the RRD header "
            f"{RRD_MAGIC.decode()}…; got {head[:4]!r})"
        )
    proc = subprocess.run(
        [rerun_binary(), "rrd", "verify", str(path)], capture_output=True, text=True, check=False
    )
    out = f"{proc.stdout}\n{proc.stderr}"
    counted = _VERIFIED.search(out)
    if proc.returncode != 0 or (counted is not None and int(counted.group(1)) < 1):
        lines = [ln for ln in out.strip().splitlines() if ln.strip()]
        why = next((ln for ln in lines if ln.startswith("Error")), lines[-1] if lines else "")
        raise ConfigError(f"recording {path} fails `rerun rrd verify`: {why.strip()}")


def has_display() -> bool:
    """Whether a viewer window can open here (X11 or Wayland on Linux; always elsewhere)."""
    if not sys.platform.startswith("linux"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def replay(
    path: Annotated[
        Path, typer.Argument(help="A .rrd recording (mjtestbed episode run --record).")
    ],
    check: Annotated[
        bool, typer.Option(help="Only verify the file and count its manifests; open no viewer.")
    ] = False,
) -> None:
    """Verify a recording and open it in the rerun viewer.

    The same as running: rerun FILE (the command returns when the viewer closes). With --check,
    only verify it (headless machines, CI).
    """
    from mjtestbed.recording import read_manifests

    verify(path)
    try:
        n = len(read_manifests(path))
    except (RuntimeError, OSError, ValueError) as exc:
        raise ConfigError(f"recording {path} cannot be read: {exc}") from exc
    err = Console(stderr=True, soft_wrap=True)
    err.print(f"{path}: verified, {n} manifests on timeline 'tick'", highlight=False)
    if check:
        return
    if not has_display():
        err.print(
            f"no display (DISPLAY/WAYLAND_DISPLAY unset): the viewer cannot open a window here; "
            f"use `rerun {path}` on a machine with a screen, or --check",
            highlight=False,
        )
        return
    # The viewer is this command's child, like `rerun FILE`: it runs until its window is closed
    # and dies with this command however the command ends (no viewer is ever left behind).
    viewer = subprocess.Popen([rerun_binary(), str(path)], preexec_fn=die_with_parent)
    try:
        code = viewer.wait()
    except KeyboardInterrupt:
        viewer.terminate()
        try:
            viewer.wait(timeout=5)
        except subprocess.TimeoutExpired:
            viewer.kill()
        raise typer.Exit(130) from None
    if code != 0:
        raise typer.Exit(code)
