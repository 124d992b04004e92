"""``mjtestbed replay FILE.rrd``: verify a recording, then open it in the rerun viewer.

``--web`` serves rerun's web viewer (from the rerun-sdk wheel) instead of opening a window and
prints the URL to open, for a recording on a machine without a screen.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from mjtestbed.errors import ConfigError, ResourceError
from mjtestbed.recording.viewer import has_display, rerun_binary
from mjtestbed.runtime.procs import die_with_parent

__all__ = ["GrpcPort", "ViewerBind", "WebPort", "has_display", "replay", "rerun_binary", "verify"]

ViewerBind = Annotated[
    str,
    typer.Option(
        help="Web viewer: the address its servers listen on (0.0.0.0: every interface; the "
        "default, loopback, is reached from elsewhere through an SSH tunnel)."
    ),
]
WebPort = Annotated[
    int, typer.Option(min=0, max=65535, help="Web viewer: HTTP port of the page (0: a free one).")
]
GrpcPort = Annotated[
    int,
    typer.Option(
        min=0, max=65535, help="Web viewer: port of the data relay the page reads (0: a free one)."
    ),
]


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


def replay(
    path: Annotated[
        Path, typer.Argument(help="A .rrd recording (mjtestbed episode run --record).")
    ],
    check: Annotated[
        bool,
        typer.Option(
            help="Only verify the file and count its manifests; open no viewer. An incomplete "
            "recording (an interrupted run) fails with exit 2."
        ),
    ] = False,
    web: Annotated[
        bool,
        typer.Option(
            "--web", help="Serve the web viewer and print the URL to open (until Ctrl-C)."
        ),
    ] = False,
    viewer_bind: ViewerBind = "127.0.0.1",
    web_port: WebPort = 0,
    grpc_port: GrpcPort = 0,
    as_json: Annotated[
        bool,
        typer.Option(
            "--json",
            help='Print {"path", "manifests", "last_tick", "complete"} as one JSON object on '
            "stdout (not with --web, whose stdout is the URL).",
        ),
    ] = False,
) -> None:
    """Verify a recording and open it in the rerun viewer.

    The same as running: rerun FILE (the command returns when the viewer closes). With --web,
    serve the web viewer instead and print its URL (it serves until Ctrl-C). With --check,
    only verify it (headless machines, CI).
    """
    from mjtestbed.recording.recorder import read_recording

    if as_json and web:
        raise ConfigError("--json and --web both use stdout (the URL): give one")
    verify(path)
    try:
        episode = read_recording(path)
    except (RuntimeError, OSError, ValueError) as exc:
        raise ConfigError(f"recording {path} cannot be read: {exc}") from exc
    n = len(episode.manifests)
    err = Console(stderr=True, soft_wrap=True)
    if as_json:
        doc = {"path": str(path), "manifests": n, "last_tick": episode.last_tick}
        sys.stdout.write(json.dumps({**doc, "complete": not n or episode.complete}) + "\n")
        sys.stdout.flush()
    if n and not episode.complete:
        # Manifests but no summary: the run stopped before its end (Ctrl-C, a crash); its ticks
        # are readable. (A recording of something else holds neither.)
        incomplete = (
            f"recording {path} is incomplete: ended at tick {episode.last_tick} "
            f"({n} manifests, no episode summary: the run was interrupted)"
        )
        if check:
            raise ConfigError(incomplete)
        err.print(f"[yellow]warning:[/] {incomplete}", highlight=False)
    else:
        err.print(f"{path}: verified, {n} manifests on timeline 'tick'", highlight=False)
    if check:
        return
    if web:
        serve_web(path, bind=viewer_bind, web_port=web_port, grpc_port=grpc_port, err=err)
        return
    if not has_display():
        err.print(
            f"no display (DISPLAY/WAYLAND_DISPLAY unset): the viewer cannot open a window here; "
            f"use `rerun {path}` on a machine with a screen, --web (a browser), or --check",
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


def serve_web(path: Path, *, bind: str, web_port: int, grpc_port: int, err: Console) -> None:
    """Serve ``path`` in rerun's web viewer until Ctrl-C (or SIGTERM); print the URL on stdout.

    The server is this command's child and dies with it, however the command ends.
    """
    from mjtestbed.recording.viewer import start_web_viewer

    viewer = start_web_viewer(path, bind=bind, web_port=web_port, grpc_port=grpc_port)
    try:
        sys.stdout.write(f"web viewer: {viewer.web_url}\n")
        sys.stdout.flush()
        err.print("serving until Ctrl-C", highlight=False)
        code = viewer.wait()
    finally:
        viewer.close()  # Ctrl-C and SIGTERM arrive here as KeyboardInterrupt
    raise ResourceError(
        f"the web viewer stopped by itself (status {code}): {viewer.last_output() or 'no output'}",
        70,
    )
