"""The web front: rerun's page served with nothing external, every other file as rerun sent it."""

from __future__ import annotations

import http.client
import re
import socket
from urllib.parse import urlsplit

import pytest

from mjtestbed.errors import ResourceError
from mjtestbed.recording.viewer import start_web_viewer
from mjtestbed.recording.web_front import WebFront, offline_page

# a tag that fetches from outside (the page's script that adds analytics on app.rerun.io alone
# is a string in code, not a tag)
_EXTERNAL = re.compile(r"""<[a-z]+\b[^>]*\b(?:href|src)=["']https?://[^>]*>""")


def _get(port: int, path: str, method: str = "GET") -> tuple[int, dict[str, str], bytes]:
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
    try:
        conn.request(method, path)
        reply = conn.getresponse()
        return reply.status, {k.lower(): v for k, v in reply.getheaders()}, reply.read()
    finally:
        conn.close()


def test_offline_page_drops_the_font_links_and_turns_analytics_off():
    html = """<head>
    <link rel="icon" href="favicon.ico" />
    <link rel="preconnect" href="https://fonts.googleapis.com" />
    <link rel="preconnect" href="https://fonts.gstatic.com" crossorigin />
    <link
      href="https://fonts.googleapis.com/css2?family=Inter:wght@100;500&display=swap"
      rel="stylesheet"
    />
    <meta name="rerun-analytics" content="on" />
    </head>"""
    page = offline_page(html)
    assert "fonts.g" not in page
    assert '<link rel="icon" href="favicon.ico" />' in page  # local links stay
    assert '<meta name="rerun-analytics" content="off" />' in page


def test_the_served_page_links_nothing_outside_and_the_wasm_streams_whole(rerun_env):
    with start_web_viewer() as view:
        parts = urlsplit(view.web_url)
        assert parts.hostname == "127.0.0.1"
        status, headers, body = _get(parts.port, "/?" + parts.query)
        assert status == 200 and headers["content-type"].startswith("text/html")
        page = body.decode()
        assert "<title>Rerun Viewer</title>" in page  # rerun's page, rewritten
        assert not _EXTERNAL.findall(page), _EXTERNAL.findall(page)
        assert 'name="rerun-analytics" content="off"' in page
        assert int(headers["rerun-final-length"]) == len(body)
        # the viewer's code comes through unchanged, its length said up front
        status, headers, body = _get(parts.port, "/re_viewer_bg.wasm")
        assert status == 200 and body[:4] == b"\0asm"
        assert int(headers["content-length"]) == len(body) > 1_000_000
        status, headers, body = _get(parts.port, "/re_viewer_bg.wasm", "HEAD")
        assert status == 200 and body == b"" and int(headers["content-length"]) > 1_000_000
        assert _get(parts.port, "/no-such-file")[0] == 404
    with pytest.raises(OSError):  # closed with the viewer
        socket.create_connection(("127.0.0.1", parts.port), timeout=1).close()


def test_a_taken_port_is_a_resource_error_that_names_it():
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(ResourceError, match=f"127.0.0.1:{port} is already in use") as err:
            WebFront("127.0.0.1", port, upstream=("127.0.0.1", 9))
    assert err.value.exit_code == 69
