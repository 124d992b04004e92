"""`mjtestbed sil --physics external` against the real mjtestbed_mirror: the kernel publishes the
spawn manifest until the first telemetry arrives, the mirror answers every manifest with a
TelemetryPacket, and the loop runs closed."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from mjtestbed.kernel.kernel import EnvironmentLogicKernel
from mjtestbed.transport.udp import ManifestReceiver

# The C++ build helper of the Unreal tests (a module-scoped fixture), reused as it is.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "unreal"))
from test_kernel_sil import _free_udp_port
from test_mirror_loopback import _read_listening_port, mirror_bin  # noqa: F401 (a fixture)

RATE_HZ = 30
DURATION_S = 3
ENTITIES = 4


def test_spawn_manifest_is_tick_0_without_side_effects(base_config):
    cfg = base_config.override({"entities": 3})
    k = EnvironmentLogicKernel(cfg, 2)
    spawn = k.spawn_manifest()
    assert spawn.tick == 0 and [e.id for e in spawn.entities][-1] == "goal"
    # The kinematic backend places vehicles exactly as the spawn manifest does.
    assert k.reset().to_json_bytes() == spawn.to_json_bytes()
    after = [k.step().manifest.to_json_bytes() for _ in range(30)]
    plain = EnvironmentLogicKernel(cfg, 2)
    plain.reset()
    assert [plain.step().manifest.to_json_bytes() for _ in range(30)] == after


def test_sil_external_physics_closes_the_loop_with_the_mirror(
    mirror_bin: Path,  # noqa: F811 (the imported fixture)
    tmp_path: Path,
) -> None:
    telemetry_port = _free_udp_port()
    mirror = subprocess.Popen(
        [
            str(mirror_bin),
            "--port",
            "0",
            "--duration",
            "120",
            "--idle-timeout",
            "2",
            "--telemetry-to",
            f"127.0.0.1:{telemetry_port}",
            "--json",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        port = _read_listening_port(mirror)
        with ManifestReceiver(port=0) as python_side:
            sil = subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "mjtestbed",
                    "sil",
                    "--physics",
                    "external",
                    "--rate",
                    str(RATE_HZ),
                    "--duration",
                    str(DURATION_S),
                    "--entities",
                    str(ENTITIES),
                    "--manifest-to",
                    f"127.0.0.1:{port}",
                    "--manifest-to",
                    f"127.0.0.1:{python_side.address[1]}",
                    "--telemetry-port",
                    str(telemetry_port),
                    "--command-port",
                    "0",
                    "--json",
                ],
                capture_output=True,
                text=True,
                timeout=150,
                env={**os.environ, "MUJOCO_GL": "disable"},
                cwd=tmp_path,
            )
            assert sil.returncode == 0, sil.stdout[-2000:] + sil.stderr[-2000:]
            received = python_side.poll()
            py_dropped = python_side.stats.dropped_total
        out, err = mirror.communicate(timeout=30)
    finally:
        if mirror.poll() is None:
            mirror.kill()
            mirror.communicate()
    assert mirror.returncode == 0, err
    stats = json.loads(sil.stdout.strip().splitlines()[-1])
    summary = json.loads(out)

    # Manifests flowed: spawn manifests (tick 0) first, then every tick of the session.
    n_ticks = RATE_HZ * DURATION_S
    assert stats["ticks"] == n_ticks
    assert stats["spawn_manifests"] >= 1
    ticks = [m.tick for m in received]
    assert ticks[: stats["spawn_manifests"] + 1] == [0] * (stats["spawn_manifests"] + 1)
    assert ticks[stats["spawn_manifests"] :] == list(range(n_ticks + 1))
    assert stats["manifests_sent"] == 2 * len(received)
    assert summary["manifests_received"] == len(received)
    assert (summary["first_tick"], summary["last_tick"], summary["ticks_missing"]) == (
        0,
        n_ticks,
        0,
    )
    assert summary["entities"] == stats["entities"] == ENTITIES + 1  # vehicles + goal
    # Telemetry was consumed: the mirror answered the manifests, the kernel used its packets.
    assert summary["telemetry"]["sent"] >= n_ticks and summary["telemetry"]["errors"] == 0
    assert 0 < stats["telemetry_packets"] <= summary["telemetry"]["sent"]
    lead = [next(e for e in m.entities if e.id == "vehicle-0") for m in received]
    assert all(e.position_m == lead[0].position_m for e in lead)  # the mirror echoes the pose
    # Nothing was dropped anywhere.
    assert summary["invalid_packets"] == 0, summary["first_invalid_error"]
    assert py_dropped == 0
    for channel in ("telemetry", "commands"):
        assert sum(stats["dropped"][channel].values()) == 0, stats["dropped"]
