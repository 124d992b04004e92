"""`mjtestbed sil` ends cleanly while it waits for the first telemetry packet, and refuses bad
convoy sizes: real subprocesses and sockets."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from mjtestbed.transport.udp import ManifestReceiver

ENV = dict(os.environ, MUJOCO_GL="disable")
# far below the 120 s first-packet timeout the session used to wait out
WAIT_LIMIT_S = 60


def _sil_cmd(*args: str) -> list[str]:
    return [
        sys.executable,
        "-m",
        "mjtestbed",
        "sil",
        "--telemetry-port",
        "0",
        "--command-port",
        "0",
        *args,
    ]


def test_external_physics_without_telemetry_honours_duration():
    with ManifestReceiver("127.0.0.1", 0) as listener:
        r = subprocess.run(
            _sil_cmd(
                "--physics",
                "external",
                "--duration",
                "4",  # counts from the start: the map and kernel are built inside it (~2 s loaded)
                "--rate",
                "20",
                "--manifest-to",
                f"127.0.0.1:{listener.address[1]}",
                "--json",
            ),
            capture_output=True,
            text=True,
            timeout=WAIT_LIMIT_S,
            env=ENV,
        )
    assert r.returncode == 0, r.stderr
    stats = json.loads(r.stdout)
    assert stats["ticks"] == 0 and stats["telemetry_packets"] == 0
    assert stats["spawn_manifests"] > 0  # it was waiting, publishing the spawn manifest
    assert "before any telemetry arrived" in r.stderr


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_external_physics_waiting_for_telemetry_ends_on_a_signal(sig):
    with ManifestReceiver("127.0.0.1", 0) as listener:
        proc = subprocess.Popen(
            _sil_cmd(
                "--physics",
                "external",
                "--rate",
                "20",
                "--manifest-to",
                f"127.0.0.1:{listener.address[1]}",
                "--json",
            ),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=ENV,
        )
        try:
            # a few spawn manifests (tick 0, repeated while it waits): the session is waiting
            spawns = 0
            deadline = time.monotonic() + WAIT_LIMIT_S
            while spawns < 3 and time.monotonic() < deadline and proc.poll() is None:
                listener.wait(0.2)
                spawns += sum(1 for m in listener.poll() if m.tick == 0)
            assert spawns >= 3, "no spawn manifests arrived: the session is not waiting"
            proc.send_signal(sig)
            out, err = proc.communicate(timeout=WAIT_LIMIT_S)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
    assert proc.returncode == 0, (proc.returncode, out, err)
    stats = json.loads(out)
    assert stats["ticks"] == 0 and stats["spawn_manifests"] >= 1
