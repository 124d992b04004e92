"""``mjtestbed replay FILE --web`` in a real browser (Debian's headless Chromium, Playwright).

The viewer draws everything on a canvas, so the test reads what it shows the way a screen
reader would: rerun's web viewer answers ``egui_inspection`` requests (``WebHandle.inspect``,
MessagePack) with its AccessKit tree, which holds every widget's label and bounds. The views
are found there by name, and a screenshot of the page is cut to their bounds.
"""

from __future__ import annotations

import base64
import io
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import msgpack
import numpy as np
import psutil
import pytest
from PIL import Image

from mjtestbed.recording.recorder import ROUTE_COLOR, VIEW_3D, VIEW_MAP, vehicle_color

CHROMIUM = "/usr/bin/chromium"
# WebGL on the CPU: headless Chromium has no GPU here (FACTS.md, "A real browser").
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--ignore-gpu-blocklist",
]
LOAD_TIMEOUT_S = 240.0  # the page needs ~30-40 s on 2 idle cores; far more under load
STREAMS_PANE = "_streams_tree"
TOP_LEVEL = ("episode", "map", "vehicle", "world")  # what the recorder writes at the root


def _replay_web(rrd: Path, env: dict[str, str]) -> tuple[subprocess.Popen, str]:
    """Start ``mjtestbed replay RRD --web`` (SIGINT at its default) and read the URL it prints."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "mjtestbed", "replay", str(rrd), "--web"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        # a background shell hands its jobs SIGINT ignored; Ctrl-C must reach this one
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    line = proc.stdout.readline()
    found = re.search(r"http://\S+", line)
    if found is None:
        proc.kill()
        _, err = proc.communicate(timeout=30)
        raise AssertionError(f"replay --web printed no URL: {line!r} {err}")
    return proc, found.group(0)


def _end(proc: subprocess.Popen, sig: int) -> tuple[int, str]:
    """Send ``sig``, wait for the process and close its pipes; its status and stderr."""
    if proc.poll() is None:
        proc.send_signal(sig)
    try:
        _, err = proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
    return proc.returncode, err


def _port_open(url: str) -> bool:
    host, port = re.match(r"http://([^:/]+):(\d+)", url).groups()
    try:
        with socket.create_connection((host, int(port)), timeout=1):
            return True
    except OSError:
        return False


def _nodes(obj):
    """Every AccessKit node of an inspection reply, as ``(role, properties)``.

    Nodes are serialised as arrays ``[role, ..., {label, value, bounds, ...}]``; walking the
    whole reply keeps the test independent of the envelope around them.
    """
    if isinstance(obj, dict):
        for v in obj.values():
            yield from _nodes(v)
    elif isinstance(obj, list):
        if len(obj) >= 2 and isinstance(obj[0], str) and isinstance(obj[-1], dict):
            yield obj[0], obj[-1]
        for v in obj:
            yield from _nodes(v)


def _tree(page) -> list[tuple[str, dict]]:
    raw = page.evaluate(
        "async (b) => Array.from(await window._handle.inspect(new Uint8Array(b)))",
        list(msgpack.packb("GetTree")),
    )
    return list(_nodes(msgpack.unpackb(bytes(raw), strict_map_key=False)))


def _names(tree) -> set[str]:
    """Every widget's label or value in one frame's tree."""
    return {p.get("label") or p.get("value") or "" for _, p in tree}


def _panes(tree) -> dict[str, tuple[float, float, float, float]]:
    return {
        p["label"]: tuple(p["bounds"])
        for role, p in tree
        if role == "pane" and p.get("label") and p.get("bounds")
    }


def _screenshot(cdp) -> np.ndarray:
    png = base64.b64decode(cdp.send("Page.captureScreenshot", {"format": "png"})["data"])
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))


def _near(img: np.ndarray, rgb, tol: int = 25) -> np.ndarray:
    """Pixels within ``tol`` of colour ``rgb`` in every channel (a bool mask)."""
    return np.all(np.abs(img.astype(np.int16) - np.asarray(rgb, np.int16)) <= tol, axis=-1)


def _dilate(mask: np.ndarray, px: int) -> np.ndarray:
    out = mask.copy()
    for dy in range(-px, px + 1):
        for dx in range(-px, px + 1):
            out |= np.roll(np.roll(mask, dy, axis=0), dx, axis=1)
    return out


def _node(page, label: str) -> dict:
    return next(p for _, p in _tree(page) if p.get("label") == label)


def _click(page, label: str) -> None:
    x0, y0, x1, y1 = _node(page, label)["bounds"]
    page.mouse.click((x0 + x1) / 2, (y0 + y1) / 2)


def _pause_at(page, tick: int) -> None:
    """Stop playback at ``tick``, as a person would: the play/pause button, then the tick typed
    into the time panel's "Current time" field.

    Each inspection is answered by a frame of the viewer's, so a tree read after an input is a
    frame that took the input in (software WebGL draws a frame in about a second, far slower
    under load): the steps wait for frames, not for fixed times."""
    for _ in range(2):  # the viewer plays a recording it opens: the first click pauses it
        _click(page, "Toggle play/pause")
        _click(page, "Current time")  # (the frame whose tree this reads took the first click)
        _tree(page)  # a frame took this click in: the field has the keyboard
        page.keyboard.press("Control+A")
        page.keyboard.type(str(tick))
        page.keyboard.press("Enter")
        deadline = time.monotonic() + 30.0
        while _node(page, "Current time").get("value") != f"#{tick}":
            if time.monotonic() > deadline:
                break
        else:
            # there; were it playing, the cursor would have moved on by the next read
            time.sleep(2.0)
            if _node(page, "Current time").get("value") == f"#{tick}":
                return
    raise AssertionError(f"the time cursor did not stay at tick {tick}")


def _coloured_share(img: np.ndarray, bounds) -> float:
    """Share of a view's pixels that are clearly coloured (the terrain classes' greens, yellows
    and reds); the viewer's own chrome, an empty view and a loading one are grey."""
    x0, y0, x1, y1 = (round(v) for v in bounds)
    crop = img[y0:y1, x0:x1].astype(np.int16)
    spread = crop.max(axis=2) - crop.min(axis=2)
    return float((spread > 60).mean())


@pytest.mark.slow
def test_replay_web_shows_the_recording_in_a_real_browser(short_rrd, rerun_env):
    from playwright.sync_api import sync_playwright

    assert Path(CHROMIUM).is_file(), f"{CHROMIUM} is missing: `make deps` installs chromium"
    proc, url = _replay_web(short_rrd, rerun_env)
    try:
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            page = browser.new_page(viewport={"width": 1024, "height": 760})
            # nothing leaves the machine (rerun's own page links web fonts and analytics)
            asked: list[str] = []
            page.on("request", lambda r: asked.append(r.url))
            page.route(re.compile(r"^https?://(?!127\.0\.0\.1[:/]).*"), lambda r: r.abort())
            page.goto(url + "&renderer=webgl")
            page.wait_for_function("window._handle !== undefined", timeout=LOAD_TIMEOUT_S * 1000)
            deadline = time.monotonic() + LOAD_TIMEOUT_S
            # the recording's default blueprint arrives: its views, by name (a frame's tree may
            # lack a view that is still being laid out, so the names seen are gathered)
            wanted = {VIEW_3D, VIEW_MAP, "fuel %", "events and service", STREAMS_PANE}
            seen: set[str] = set()
            while not wanted <= seen:
                assert time.monotonic() < deadline, f"the views never appeared: {sorted(seen)}"
                seen |= _panes(_tree(page)).keys()

            cdp = page.context.new_cdp_session(page)
            shares = (0.0, 0.0)
            while min(shares) < 0.10:
                assert time.monotonic() < deadline, f"the views stayed blank: {shares}"
                panes = _panes(_tree(page))
                if not {VIEW_3D, VIEW_MAP} <= panes.keys():
                    continue
                img = _screenshot(cdp)
                shares = (
                    _coloured_share(img, panes[VIEW_3D]),
                    _coloured_share(img, panes[VIEW_MAP]),
                )
            # the 3-D view shows the terrain (its camera frames it), the map view the classes
            assert shares[0] >= 0.10 and shares[1] >= 0.10

            # The lead's trail lies along its planned route in the 3-D view: the recording opens
            # at its last tick, where the trail is drawn; at tick 0 it is not (a render without
            # it). Compare the pixels along the route (the route's light blue, seen at tick 0).
            x0, y0, x1, y1 = (round(v) for v in panes[VIEW_3D])
            deadline_trail = time.monotonic() + 120
            while True:
                with_trail = _screenshot(cdp)[y0:y1, x0:x1]
                drawn = _near(with_trail, vehicle_color(0))
                if drawn.sum() >= 150 or time.monotonic() > deadline_trail:
                    break
                time.sleep(2)

            # the Streams panel lists the recording's entities (scrolled through, as a person
            # would: it shows a few rows at a time)
            listed: set[str] = set()
            names: set[str] = set()  # every label and value read, in any frame
            for _ in range(60):
                tree = _tree(page)
                names |= _names(tree)
                streams = _panes(tree).get(STREAMS_PANE)
                if streams is None:
                    continue
                left, top, right, bottom = streams  # (the 3-D view's crop stays in x0 .. y1)
                for role, p in tree:
                    b = p.get("bounds")
                    if role == "button" and p.get("label") and b and top <= b[1] and b[3] <= bottom:
                        listed.add(p["label"].rstrip("/"))
                if set(TOP_LEVEL) <= listed:
                    break
                page.mouse.move((left + right) / 2, (top + bottom) / 2)
                # half the panel a step: shorter than the panel less a row (rows are 24 px
                # high), so each row lies wholly inside the panel in some frame
                page.mouse.wheel(0, (bottom - top) / 2)
            assert set(TOP_LEVEL) <= listed, sorted(listed)
            assert {"config", "seed"} <= listed  # episode/ opens expanded
            # the recording is listed by its name ("supply-run, seed 3"), never "<unknown>", in
            # every frame read; under load the panel that names it can lag a few frames behind
            # the Streams panel, so wait for it
            deadline_name = time.monotonic() + 60
            while not any(n.startswith("supply-ru") for n in names):
                assert time.monotonic() < deadline_name, sorted(n for n in names if n)
                time.sleep(1)
                names |= _names(_tree(page))
            assert "<unknown>" not in names
            # the page asked the internet for nothing: no examples manifest (hence no error
            # toast), no web font, no analytics
            external = {u.split("?")[0] for u in asked if not u.startswith("http://127.0.0.1")}
            assert not external, external

            # then the same view at tick 0 (the Streams panel was read at the last tick)
            _pause_at(page, 0)
            _tree(page)  # a frame drawn at tick 0
            without = _screenshot(cdp)[y0:y1, x0:x1]
            along = _dilate(_near(without, ROUTE_COLOR), 4)  # the route, and a few pixels beside it
            assert along.sum() >= 200, "the planned route is not in the 3-D view"
            trail_px = drawn & along
            at_start = _near(without, vehicle_color(0)) & along  # the box at the start, no trail
            assert trail_px.sum() >= 150, (trail_px.sum(), drawn.sum(), at_start.sum())
            assert at_start.sum() <= trail_px.sum() / 4, (trail_px.sum(), at_start.sum())
            route_cols = np.flatnonzero(along.any(axis=0))
            trail_cols = np.flatnonzero(trail_px.any(axis=0))
            # not a blob (the box): a line along a good part of the route
            assert np.ptp(trail_cols) >= 0.3 * np.ptp(route_cols), (trail_cols, route_cols)

            code, err = _end(proc, signal.SIGINT)
            assert code == 130, err  # Ctrl-C ends it
            assert not _port_open(url)  # and the viewer server went with it
            # the open page keeps what it received (as after a live session's end)
            time.sleep(2.0)
            bounds = _panes(_tree(page)).get(VIEW_3D, panes[VIEW_3D])
            assert _coloured_share(_screenshot(cdp), bounds) >= 0.10
            browser.close()
    finally:
        _end(proc, signal.SIGINT)


def test_replay_web_dies_with_a_killed_parent(short_rrd, rerun_env):
    proc, url = _replay_web(short_rrd, rerun_env)
    try:
        viewers = psutil.Process(proc.pid).children(recursive=True)
        assert viewers and _port_open(url)
    finally:
        _end(proc, signal.SIGKILL)  # no handler runs: only the parent-death signal acts
    _, alive = psutil.wait_procs(viewers, timeout=10)
    assert not alive, alive
    assert not _port_open(url)


def test_replay_web_serves_the_viewer_page_until_sigterm(short_rrd, rerun_env):
    proc, url = _replay_web(short_rrd, rerun_env)
    try:
        from urllib.request import urlopen

        with urlopen(url, timeout=30) as r:  # the viewer bundled in the rerun-sdk wheel
            page = r.read().decode()
        assert "re_viewer" in page and "<canvas" in page
    finally:
        code, err = _end(proc, signal.SIGTERM)
    assert code == 143, err
    assert not _port_open(url)


def test_replay_web_on_a_taken_port_is_one_line_with_the_port_status(short_rrd, rerun_env):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        cmd = [sys.executable, "-m", "mjtestbed", "replay", str(short_rrd), "--web"]
        r = subprocess.run(
            [*cmd, "--web-port", str(port)],
            capture_output=True,
            text=True,
            env=rerun_env,
            timeout=120,
        )
    assert r.returncode == 69, r.stderr  # EX_UNAVAILABLE, like any port the testbed finds taken
    assert "already in use" in r.stderr and "Traceback" not in r.stderr
    assert r.stdout == ""  # no URL for a server that never ran
