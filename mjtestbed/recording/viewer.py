"""The rerun viewer as a child process (a native window, or a web viewer server) that dies with us.

``rerun`` on PATH in a virtual environment is a Python script that runs the real viewer binary
(bundled in the ``rerun_cli`` package) as *its* child: a parent-death signal set on the script
would not reach the viewer, so :func:`rerun_binary` finds the binary itself and every viewer is
started from it with :func:`mjtestbed.runtime.procs.die_with_parent` (it dies with this process,
however this process ends, and a Ctrl-C at the terminal reaches only us, who then stop it).

:func:`start_web_viewer` runs ``rerun --serve-web``: an HTTP server with the web viewer that
ships inside the rerun-sdk wheel (nothing is downloaded) and a gRPC relay that buffers what an
SDK streams to it, or serves a ``.rrd`` file, to every browser that connects.
"""

from __future__ import annotations

import collections
import importlib.util
import os
import re
import shutil
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import quote

from mjtestbed.errors import ConfigError, ResourceError
from mjtestbed.recording.web_front import WebFront
from mjtestbed.runtime.procs import die_with_parent

_ANSI = re.compile(r"\x1b\[[0-9;]*[A-Za-z]")  # rerun colours its log even into a pipe
_LOOPBACK = ("127.0.0.1", "localhost", "::1")
_WILDCARD = ("0.0.0.0", "::", "")


OFFLINE_EXAMPLES = "manifest_url=" + quote("data:application/json,[]", safe="")
"""The page's query that hands the viewer an empty list of examples: without it the page fetches
``app.rerun.io/.../examples_manifest.json`` for its welcome screen (and, offline, shows an error
toast). The page's web-font links and analytics are taken out by
:class:`~mjtestbed.recording.web_front.WebFront`."""


def rerun_binary() -> str:
    """The rerun viewer executable.

    ``RERUN_CLI_PATH`` when set, else the binary bundled in the ``rerun_cli`` package of this
    Python, else ``rerun`` beside this Python or on PATH (which may be a launcher script).

    Raises:
        ConfigError: none is found.
    """
    override = os.environ.get("RERUN_CLI_PATH")
    if override:
        return override
    spec = importlib.util.find_spec("rerun_cli")
    if spec is not None and spec.origin is not None:
        bundled = Path(spec.origin).with_name("rerun")
        if bundled.is_file() and os.access(bundled, os.X_OK):
            return str(bundled)
    local = Path(sys.executable).with_name("rerun")
    if local.is_file():
        return str(local)
    found = shutil.which("rerun")
    if found is None:
        raise ConfigError("the rerun viewer is not installed (pip install rerun-sdk)")
    return found


def has_display() -> bool:
    """Whether a viewer window can open here (X11 or Wayland on Linux; always elsewhere)."""
    if not sys.platform.startswith("linux"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that is free on ``host`` now (the OS's pick)."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.bind((host if host not in _WILDCARD else "", 0))
        return int(s.getsockname()[1])


def _accepts(host: str, port: int) -> bool:
    try:
        with socket.create_connection((host, port), timeout=0.5):
            return True
    except OSError:
        return False


def grpc_url(host: str, port: int) -> str:
    """The ``rerun+http://HOST:PORT/proxy`` URL an SDK streams to and a viewer reads from."""
    return f"rerun+http://{host}:{port}/proxy"


@dataclass
class ViewerProcess:
    """A running viewer (or web viewer server) started by this process.

    Attributes:
        proc: the ``rerun`` process.
        grpc_url: where an SDK streams to (``rerun+http://…/proxy``).
        web_url: the page to open in a browser (a web viewer), else None.
    """

    proc: subprocess.Popen
    grpc_url: str
    web_url: str | None = None
    front: WebFront | None = None
    _tail: collections.deque = field(default_factory=lambda: collections.deque(maxlen=20))
    _drainer: threading.Thread | None = None

    def wait(self) -> int:
        """Wait for the viewer to exit (its window closed, or it was stopped); its status."""
        return self.proc.wait()

    def close(self, timeout_s: float = 5.0) -> None:
        """Stop the viewer (and its web front): SIGTERM, then SIGKILL after ``timeout_s``."""
        if self.front is not None:
            self.front.close()
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self._drainer is not None:
            self._drainer.join(timeout=timeout_s)  # it reads the pipe to its end
        if self.proc.stdout is not None and (self._drainer is None or not self._drainer.is_alive()):
            self.proc.stdout.close()

    def last_output(self) -> str:
        """The viewer's last lines of output (for error messages)."""
        return "\n".join(self._tail)

    def __enter__(self) -> ViewerProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _drain(view: ViewerProcess, echo: bool) -> None:
    """Read the viewer's output so its pipe never fills; keep the tail, echo warnings."""
    assert view.proc.stdout is not None
    for raw in view.proc.stdout:
        line = _strip_ansi(raw.rstrip("\n"))
        view._tail.append(line)
        if echo and (" WARN " in line or " ERROR " in line):
            sys.stderr.write(f"rerun: {line}\n")


def _strip_ansi(text: str) -> str:
    return _ANSI.sub("", text)


def _start(
    args: list[str], ports: list[tuple[str, int]], timeout_s: float, *, echo: bool
) -> ViewerProcess:
    """Start ``rerun ARGS`` tied to this process; return once every port accepts connections."""
    proc = subprocess.Popen(
        [rerun_binary(), *args],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        errors="replace",
        preexec_fn=die_with_parent,
    )
    view = ViewerProcess(proc, "")
    view._drainer = threading.Thread(
        target=_drain, args=(view, echo), name="rerun-output", daemon=True
    )
    view._drainer.start()
    deadline = time.monotonic() + timeout_s
    waiting = list(ports)
    while waiting:
        if proc.poll() is not None:
            time.sleep(0.1)  # let the drain thread read the last words
            why = next(
                (ln for ln in reversed(view._tail) if "WARN" in ln or "ERROR" in ln),
                view._tail[-1] if view._tail else "",
            )
            msg = (
                f"the rerun viewer exited with status {proc.returncode} before it served "
                f"{', '.join(f'{h}:{p}' for h, p in ports)}: {why.strip() or 'no output'}"
            )
            if "already in use" in why:
                raise ResourceError(f"{msg} (give other ports, or 0 for free ones)", 69)
            raise ResourceError(msg, 70)
        if time.monotonic() > deadline:
            view.close()
            raise ResourceError(
                f"the rerun viewer did not listen on {', '.join(f'{h}:{p}' for h, p in waiting)} "
                f"within {timeout_s:g} s",
                70,
            )
        waiting = [(h, p) for h, p in waiting if not _accepts(h, p)]
        if waiting:
            time.sleep(0.05)
    return view


def start_web_viewer(
    rrd: str | Path | None = None,
    *,
    bind: str = "127.0.0.1",
    web_port: int = 0,
    grpc_port: int = 0,
    timeout_s: float = 30.0,
) -> ViewerProcess:
    """Serve rerun's web viewer (and a gRPC relay) from a child ``rerun --serve-web`` process.

    The page the browser opens comes through a :class:`~mjtestbed.recording.web_front.WebFront`
    on ``web_port``, which serves it with nothing that reaches outside this machine; rerun's own
    web server listens on a free loopback port behind it.

    Args:
        rrd: a recording to serve to every browser that connects; None to relay whatever an SDK
            streams to ``grpc_url`` (a live session).
        bind: address both servers listen on (``0.0.0.0`` for every interface).
        web_port: HTTP port of the viewer page (0: a free one).
        grpc_port: port of the gRPC relay (0: a free one).
        timeout_s: how long to wait for both ports to accept connections.

    Returns:
        The running server; ``web_url`` is the page to open (it connects to the relay).

    Raises:
        ConfigError: the recording does not exist.
        ResourceError: rerun failed to serve (exit status 69: a port is taken; 70: it died).
    """
    if rrd is not None and not Path(rrd).is_file():
        raise ConfigError(f"recording {rrd} does not exist")
    grpc_port = grpc_port or free_port(bind)
    if web_port and web_port == grpc_port:
        raise ConfigError(f"--web-port and --grpc-port are both {web_port}: give two ports")
    probe = "127.0.0.1" if bind in _WILDCARD or bind in _LOOPBACK else bind
    rerun_web_port = free_port(bind)
    # the front binds first, so that a taken --web-port fails before rerun starts
    front = WebFront(bind, web_port, upstream=(probe, rerun_web_port))
    try:
        args = ["--serve-web", "--bind", bind, "--web-viewer-port", str(rerun_web_port)]
        args += ["--port", str(grpc_port)]
        if rrd is not None:
            args.append(str(rrd))
        view = _start(args, [(probe, rerun_web_port), (probe, grpc_port)], timeout_s, echo=True)
    except BaseException:
        front.close()
        raise
    view.front = front
    web_port = front.port
    # The page's viewer connects to the relay from the browser, so both URLs name this machine
    # as the browser reaches it: loopback (or an SSH tunnel), else this host's name.
    host = "127.0.0.1" if bind in _LOOPBACK else (socket.getfqdn() if bind in _WILDCARD else bind)
    view.grpc_url = grpc_url(host, grpc_port)
    view.web_url = (
        f"http://{host}:{web_port}/?url={quote(view.grpc_url, safe='')}&{OFFLINE_EXAMPLES}"
    )
    return view


def start_native_viewer(*, grpc_port: int = 0, timeout_s: float = 30.0) -> ViewerProcess:
    """Open the native viewer window, listening for an SDK's stream on ``grpc_port``.

    Raises:
        ConfigError: no display here.
        ResourceError: the viewer failed to start.
    """
    if not has_display():
        raise ConfigError(
            "the native viewer needs a display (DISPLAY/WAYLAND_DISPLAY unset): "
            "use the web viewer (--rerun web) and open its URL in a browser"
        )
    grpc_port = grpc_port or free_port()
    view = _start(["--port", str(grpc_port)], [("127.0.0.1", grpc_port)], timeout_s, echo=False)
    view.grpc_url = grpc_url("127.0.0.1", grpc_port)
    return view
