"""ROS 2 bag export: a 10-minute, 100-vehicle recording to a rosbag2 (MCAP) in under 30 s.

Run: ``.venv/bin/python benchmarks/ros2bag.py [--entities 100] [--minutes 10] [--json]``

It records the shipped supply run on the kinematic backend with a convoy of N vehicles for M
minutes at 10 Hz (a SIL session ticks the same kernel and records the same entity paths; the
vehicles crawl at 0.15 m/s with a large tank so that no outcome ends the run early), then, in
the same process:

* floor 1: reading the recording's manifests alone (:func:`mjtestbed.recording.recorder.
  read_manifests`), what any consumer of the recording pays before doing anything;
* the export: :func:`mjtestbed.ros2.export_ros2bag` (read, decode, encode, write the bag);
* floor 2: ``rosbags``' writer alone writing as many messages of the bag's mean size on
  the same topics (what any exporter through that library pays).

It prints the times, the export's ratio to the first floor and to both floors together, the
messages and bytes written, and whether the goal (export <= 30 s) was met. Time varies between
runs on a shared 2-core machine: judge the ratios.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from rosbags.rosbag2 import StoragePlugin, Writer

from mjtestbed.kernel import load_config, run_episode
from mjtestbed.recording.recorder import read_manifests
from mjtestbed.ros2 import BagReport, export_ros2bag
from mjtestbed.ros2.bag import BAG_VERSION
from mjtestbed.ros2.types import typestore

GOAL_S = 30.0


def writer_floor(report: BagReport, size: int, path: Path) -> float:
    """Seconds for rosbags' writer to write the report's message counts of ``size`` bytes."""
    data = bytes(size)
    t0 = time.perf_counter()
    with Writer(path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP) as w:
        conns = [
            (w.add_connection(t, report.types[t], typestore=typestore()), n)
            for t, n in report.messages.items()
        ]
        for k in range(max(n for _, n in conns)):  # round robin: time order across topics
            for conn, n in conns:
                if k < n:
                    w.write(conn, k, data)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--entities", type=int, default=100)
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    args = ap.parse_args()
    ticks = max(1, round(args.minutes * 60 * 10))
    cfg = load_config(None).override(
        {
            "backend": "kinematic",
            "entities": args.entities,
            "mission.max_ticks": ticks,
            "vehicle.max_speed_mps": 0.15,
            "logistics.tank_l": 100_000.0,
        }
    )
    with tempfile.TemporaryDirectory(prefix="ros2bag-bench-") as tmp:
        rrd = Path(tmp) / "episode.rrd"
        t0 = time.perf_counter()
        summary = run_episode(cfg, args.seed, record=rrd)
        record_s = time.perf_counter() - t0

        t0 = time.perf_counter()
        manifests = read_manifests(rrd)
        floor_s = time.perf_counter() - t0

        t0 = time.perf_counter()
        report = export_ros2bag(rrd, Path(tmp) / "bag")
        export_s = time.perf_counter() - t0
        bag_bytes = sum(p.stat().st_size for p in report.path.iterdir())
        write_s = writer_floor(report, bag_bytes // report.total, Path(tmp) / "floor_bag")
        figures = {
            "ticks": summary.ticks,
            "sim_minutes": round(summary.ticks * cfg.dt_s / 60, 2),
            "manifests": len(manifests),
            "vehicles": len(report.vehicles),
            "recording_mb": round(rrd.stat().st_size / 1e6, 2),
            "record_s": round(record_s, 2),
            "floor_read_s": round(floor_s, 3),
            "export_s": round(export_s, 3),
            "floor_write_s": round(write_s, 3),
            "ratio_export_over_read": round(export_s / floor_s, 2),
            "ratio_export_over_read_plus_write": round(export_s / (floor_s + write_s), 2),
            "messages": report.total,
            "messages_per_s": round(report.total / export_s),
            "bag_mb": round(bag_bytes / 1e6, 1),
            "goal_s": GOAL_S,
            "goal_met": export_s <= GOAL_S,
        }
    if args.json:
        print(json.dumps(figures))
        return
    print(
        f"recording: {figures['sim_minutes']} min, {figures['manifests']} manifests, "
        f"{figures['vehicles']} vehicles, {figures['recording_mb']} MB (made in {record_s:.1f} s)"
    )
    print(f"floor 1 (read the manifests):             {floor_s:8.3f} s")
    print(f"floor 2 (rosbags writes as many messages): {write_s:8.3f} s")
    print(
        f"export (rosbag2, MCAP):                    {export_s:8.3f} s  = "
        f"{export_s / floor_s:.2f} x floor 1, {export_s / (floor_s + write_s):.2f} x floors 1 + 2"
    )
    print(f"  {report.total} messages ({report.total / export_s:,.0f}/s), {figures['bag_mb']} MB")
    print(f"goal: export <= {GOAL_S:.0f} s: {'met' if figures['goal_met'] else 'NOT met'}")


if __name__ == "__main__":
    main()
