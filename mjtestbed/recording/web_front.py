"""A local HTTP front for rerun's web viewer that serves its page with nothing external in it.

rerun's page is embedded in its binary. Its ``index.html`` links Google's "Inter" font (two
preconnects and a stylesheet) and switches rerun's analytics on, so a browser that opens it asks
the internet for something, and an offline machine waits for it. The viewer carries its own
fonts, so nothing is lost without them. :class:`WebFront` listens where the user's browser
connects, forwards every request to rerun's own web server on loopback, and rewrites the page
alone (:func:`offline_page`); every other file (the 49 MB ``.wasm`` among them) streams through
as rerun sent it.
"""

from __future__ import annotations

import errno
import http.client
import re
import shutil
import socket
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

from mjtestbed.errors import ResourceError
from mjtestbed.runtime.resources import EXIT_PORT_IN_USE

_FONT_LINK = re.compile(r"<link\b[^>]*https://fonts\.(?:googleapis|gstatic)\.com[^>]*>\s*")
_ANALYTICS_ON = re.compile(r'(<meta\s+name="rerun-analytics"\s+content=)"on"')
_HOP_BY_HOP = {"connection", "keep-alive", "transfer-encoding", "content-length", "server"}


def offline_page(html: str) -> str:
    """rerun's ``index.html`` without its web-font links, and with its analytics off."""
    return _ANALYTICS_ON.sub(r'\1"off"', _FONT_LINK.sub("", html))


class _Forward(BaseHTTPRequestHandler):
    """Forwards one GET or HEAD to rerun's web server; rewrites HTML pages on the way back."""

    protocol_version = "HTTP/1.1"
    server: _FrontServer

    def do_GET(self) -> None:
        self._forward(body=True)

    def do_HEAD(self) -> None:
        self._forward(body=False)

    def _forward(self, *, body: bool) -> None:
        upstream = http.client.HTTPConnection(*self.server.upstream, timeout=30)
        try:
            # ask for the bytes as stored, so that a page can be rewritten without decoding it
            upstream.request(self.command, self.path, headers={"Accept-Encoding": "identity"})
            reply = upstream.getresponse()
            headers = [(k, v) for k, v in reply.getheaders() if k.lower() not in _HOP_BY_HOP]
            is_page = reply.getheader("Content-Type", "").startswith("text/html")
            if is_page:
                page = offline_page(reply.read().decode("utf-8", "replace")).encode()
                headers = [(k, v) for k, v in headers if k.lower() != "rerun-final-length"]
                headers.append(("rerun-final-length", str(len(page))))
                self._reply(reply.status, headers, len(page))
                if body:
                    self.wfile.write(page)
                return
            length = reply.getheader("Content-Length") or reply.getheader("rerun-final-length")
            if length is None:  # unknown length: read it all, then say how long
                data = reply.read()
                self._reply(reply.status, headers, len(data))
                if body:
                    self.wfile.write(data)
                return
            self._reply(reply.status, headers, int(length))
            if body:
                shutil.copyfileobj(reply, self.wfile, 1 << 20)
        except (OSError, http.client.HTTPException) as exc:
            if not self.wfile.closed:
                try:
                    self.send_error(502, f"rerun's web server did not answer: {exc}")
                except OSError:
                    pass  # the browser went away
        finally:
            upstream.close()

    def _reply(self, status: int, headers: list[tuple[str, str]], length: int) -> None:
        self.send_response(status)
        for key, value in headers:
            self.send_header(key, value)
        self.send_header("Content-Length", str(length))
        self.end_headers()

    def log_message(self, format: str, *args: object) -> None:
        """Silent: rerun logs what matters (its 404s) itself."""


class _FrontServer(ThreadingHTTPServer):
    daemon_threads = True
    upstream: tuple[str, int]


class _FrontServer6(_FrontServer):
    address_family = socket.AF_INET6


class WebFront:
    """Serves rerun's web viewer on ``(bind, port)`` from rerun's own web server at ``upstream``.

    ``port`` 0 takes a free one (then read :attr:`port`).

    Raises:
        ResourceError: ``port`` is taken (exit status 69) or cannot be bound.
    """

    def __init__(self, bind: str, port: int, *, upstream: tuple[str, int]) -> None:
        server = _FrontServer6 if ":" in bind else _FrontServer
        try:
            self._server = server((bind, port), _Forward)
        except OSError as exc:
            where = f"the web viewer's port {bind}:{port}"
            if exc.errno == errno.EADDRINUSE:
                raise ResourceError(
                    f"{where} is already in use (give another, or 0 for a free one)",
                    EXIT_PORT_IN_USE,
                ) from exc
            raise ResourceError(f"cannot serve {where}: {exc.strerror}", 70) from exc
        self._server.upstream = upstream
        self.port = int(self._server.server_address[1])
        self._thread = threading.Thread(
            target=self._server.serve_forever, name="rerun-web-front", daemon=True
        )
        self._thread.start()

    def close(self) -> None:
        """Stop serving (idempotent)."""
        if self._thread.is_alive():
            self._server.shutdown()
            self._thread.join()
        self._server.server_close()
