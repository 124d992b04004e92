"""``mjtestbed listen`` as a real subprocess against a real UDP stream."""

from __future__ import annotations

import json
import re
import signal
import socket
import subprocess
import sys
import time

from mjtestbed.icd import example_manifest
from mjtestbed.transport import ManifestPublisher


def _start(*args: str) -> tuple[subprocess.Popen, int]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "mjtestbed", "listen", "--port", "0", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    line = proc.stderr.readline()  # "listening on 127.0.0.1:PORT (UDP)"
    match = re.search(r"listening on 127\.0\.0\.1:(\d+)", line)
    assert match, line
    return proc, int(match.group(1))


def test_listen_json_prints_one_line_per_manifest_and_counts_invalid():
    proc, port = _start("--count", "5", "--json")
    try:
        m = example_manifest(100)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
            raw.sendto(b"{not json", ("127.0.0.1", port))
            raw.sendto(m.to_json_bytes()[:-10], ("127.0.0.1", port))
        with ManifestPublisher(("127.0.0.1", port), rate_hz=50) as pub:
            for k in range(5):
                pub.publish(m.model_copy(update={"tick": k}))
        out, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    lines = out.splitlines()
    assert len(lines) == 5
    ticks = [json.loads(line)["tick"] for line in lines]
    assert ticks == [0, 1, 2, 3, 4]
    assert len(json.loads(lines[0])["entities"]) == 100
    summary = json.loads(err.strip().splitlines()[-1])["summary"]
    assert summary["valid_manifests"] == 5
    assert summary["entities"]["last"] == 100
    assert summary["invalid"]["malformed_json"] == 1
    assert summary["invalid"]["truncated"] == 1
    assert summary["verdict"].startswith("FAIL")
    assert summary["rate_hz"] > 0
    assert proc.returncode == 1  # invalid datagrams seen


def test_listen_summary_and_clean_exit_on_sigint():
    proc, port = _start()
    try:
        m = example_manifest(7)
        with ManifestPublisher(("127.0.0.1", port), rate_hz=100) as pub:
            for k in (0, 1, 2, 5):  # ticks 3 and 4 are missing
                pub.publish(m.model_copy(update={"tick": k}))
        time.sleep(0.3)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    assert "valid manifests:  4" in out
    assert "entities:         last 7" in out
    assert "tick gaps:        1 (2 ticks missing" in out
    assert "verdict:          PASS" in out
    assert "Traceback" not in err


def test_listen_stops_after_duration_with_no_data_verdict():
    t0 = time.monotonic()
    proc = subprocess.run(
        [sys.executable, "-m", "mjtestbed", "listen", "--port", "0", "--duration", "0.5"],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert time.monotonic() - t0 < 25
    assert proc.returncode == 1
    assert "NO DATA" in proc.stdout


def test_listen_spin_polls_around_each_due_manifest_and_loses_nothing():
    """``--spin-us``: after a few arrivals the listener is polling when each manifest comes;
    what it delivers and counts is the same as asleep."""
    proc, port = _start("--count", "40", "--summary-json", "--spin-us", "20000")
    try:
        m = example_manifest(100)
        with ManifestPublisher(("127.0.0.1", port), rate_hz=20) as pub:
            for k in range(40):
                pub.publish(m.model_copy(update={"tick": k}))
        out, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    summary = json.loads(out.strip().splitlines()[-1])["summary"]
    assert summary["valid_manifests"] == 40
    assert summary["ticks_missing"] == 0
    assert summary["spin_us"] == 20000
    # The clock needs 8 arrivals to learn the period; most of the other 32 come while polling
    # (a window of 25 ms in a period of 50 ms; a busy machine delays some past it; how well the
    # clock predicts is tests/transport/test_arrivals.py's).
    assert 8 <= summary["caught_spinning"] <= 32, summary


def test_listen_refuses_a_negative_spin_in_one_line():
    res = subprocess.run(
        [sys.executable, "-m", "mjtestbed", "listen", "--spin-us", "-1", "--duration", "0.1"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 2
    assert "--spin-us" in res.stderr
    assert "Traceback" not in res.stderr
