"""mjtestbed_mirror reassembles fragmented manifests (ICD 1.1) and counts every part fault."""

from __future__ import annotations

import json
import random
import socket
import subprocess
import time

from mjtestbed.icd import ScenarioManifest, example_manifest
from mjtestbed.transport import ManifestPublisher
from mjtestbed.transport.fragment import split_manifest


def _manifest(tick: int, n: int = 400) -> ScenarioManifest:
    return example_manifest(n, tick=tick, seed=tick)


def _summary(proc: subprocess.Popen[str]) -> dict:
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    return json.loads(out)


def test_mirror_reassembles_a_fragmented_stream(start_mirror) -> None:
    proc, port = start_mirror("--json", "--idle-timeout", "1.0", "--render-hz", "0")
    manifests = [_manifest(k) for k in range(10)]
    assert len(manifests[0].to_json_bytes()) > 65_507  # sent in parts
    with ManifestPublisher(("127.0.0.1", port), rate_hz=30) as pub:
        for m in manifests:
            pub.publish(m)
        parts = pub.stats.parts
    s = _summary(proc)
    assert s["manifests_received"] == 10 and s["invalid_packets"] == 0
    assert s["parts"] == parts and s["pending_manifests"] == 0
    assert (s["first_tick"], s["last_tick"], s["ticks_missing"]) == (0, 9, 0)
    assert s["entities_seen"] == 400
    pose = s["poses"]["tracked-vehicle-0000"]
    assert pose["raw_position_m"] == list(manifests[-1].entities[0].position_m)


def test_mirror_counts_shuffled_duplicated_missing_truncated_and_interleaved_parts(
    start_mirror,
) -> None:
    proc, port = start_mirror("--json", "--idle-timeout", "1.0", "--render-hz", "0")

    def parts(tick: int, seq: int) -> list[bytes]:
        return split_manifest(
            _manifest(tick).to_json_bytes(), sequence=seq, tick=tick, period_s=0.05
        )

    a, b, c, d, e = parts(0, 1), parts(1, 2), parts(2, 3), parts(3, 4), parts(4, 5)
    shuffled = a[:]
    random.Random(1).shuffle(shuffled)
    stream = [*shuffled, a[0]]  # shuffled, then a duplicate after delivery
    stream += [p for pair in zip(b, c, strict=True) for p in pair]  # interleaved: both arrive
    stream += d[:-1]  # its last part never comes: incomplete one period later
    stream += [e[0], e[1][:-10], *e[2:]]  # truncated part: incomplete too
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
        for p in stream:
            raw.sendto(p, ("127.0.0.1", port))
            time.sleep(0.002)
        time.sleep(0.3)
        raw.sendto(d[-1], ("127.0.0.1", port))  # late: stale
    s = _summary(proc)
    assert s["manifests_received"] == 3
    assert (s["first_tick"], s["last_tick"]) == (0, 2)
    assert s["invalid_by_reason"] == {"duplicate": 1, "incomplete": 2, "stale": 1, "truncated": 1}
    assert s["parts"] == len(stream) + 1


def test_mirror_round_trips_1_159_160_1000_and_5000_entities(start_mirror) -> None:
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "icd"))
    from test_icd_fragments import full_precision_manifest  # the same full-precision entities

    sizes = [1, 159, 160, 1000, 5000]
    manifests = [full_precision_manifest(n, tick=k) for k, n in enumerate(sizes)]  # built first
    proc, port = start_mirror("--json", "--idle-timeout", "3.0", "--render-hz", "0")
    with ManifestPublisher(("127.0.0.1", port), rate_hz=5) as pub:
        for m in manifests:
            pub.publish(m)
    s = _summary(proc)
    assert s["manifests_received"] == len(sizes) and s["invalid_packets"] == 0
    assert s["parts"] == pub.stats.parts > 0
    assert s["entities_seen"] == 5000
    assert s["poses"]["vehicle-4999"]["tick"] == 4
