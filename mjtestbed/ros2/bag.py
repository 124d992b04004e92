"""Write a recorded episode as a rosbag2 in MCAP storage (``mjtestbed export ros2bag``).

One more writer beside rerun, the manifest and DIS: it reads the recording
(:mod:`mjtestbed.ros2.source`) and writes every message through :mod:`mjtestbed.ros2.mapping`,
with ``rosbags``' rosbag2 writer. The bag is written in a hidden folder beside the target and
moved into place only when complete, so a failed export leaves nothing behind. The same
recording gives the same bag, byte for byte (the writer puts no wall-clock time in the file).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability
from rosbags.interfaces import QosTime as _T
from rosbags.rosbag2 import StoragePlugin, Writer

from mjtestbed.errors import ConfigError
from mjtestbed.ros2 import mapping as m
from mjtestbed.ros2.source import EpisodeSource, load_episode
from mjtestbed.ros2.types import (
    FLEET_STATUS,
    GRID_MAP,
    NAV_SAT_FIX,
    OCCUPANCY_GRID,
    ODOMETRY,
    TF_MESSAGE,
    TWIST,
    typestore,
)

__all__ = ["BAG_VERSION", "BagReport", "export_ros2bag", "export_run_dir", "write_bag"]

BAG_VERSION = 8
"""rosbag2 metadata version written (the oldest ``rosbags`` writes; ROS 2 Iron and later)."""

_LATCHED = Qos(
    QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL,
    _T(0, 0), _T(0, 0), QosLiveliness.AUTOMATIC, _T(0, 0), False,
)  # fmt: skip
"""Offered QoS of ``/tf_static``, ``/map`` and ``/grid_map``: late subscribers get them."""


@dataclass
class BagReport:
    """What an export wrote.

    Attributes:
        path: the bag folder.
        messages: messages by topic.
        types: message type by topic.
        georeferenced: NavSatFix topics were written.
        vehicles: the vehicles' testbed ids.
        custom_data: the ``custom_data`` of the bag's metadata.
    """

    path: Path
    messages: dict[str, int] = field(default_factory=dict)
    types: dict[str, str] = field(default_factory=dict)
    georeferenced: bool = False
    vehicles: list[str] = field(default_factory=list)
    custom_data: dict[str, str] = field(default_factory=dict)

    @property
    def total(self) -> int:
        """Messages written."""
        return sum(self.messages.values())


def _custom_data(src: EpisodeSource, names: dict[str, m.VehicleNames]) -> dict[str, str]:
    data = {
        "mjtestbed.source": src.path.name,
        "mjtestbed.frames": "REP 103/105: map -> vehicle_N/odom (identity) -> vehicle_N/base_link",
        "mjtestbed.vehicles": ",".join(names),
        "mjtestbed.georeferenced": "true" if src.geo is not None else "false",
        "mjtestbed.navsatfix": (
            f"written: /vehicle_N/gps/fix from {src.geo_note}"
            if src.geo is not None
            else f"absent: {src.geo_note}"
        ),
        "mjtestbed.cmd_vel": (
            "written: " + ",".join(names[e].topic("cmd_vel") for e in src.commands if e in names)
            if src.commands
            else "absent: the recording holds no commands (made before they were recorded)"
        ),
        "mjtestbed.grid": src.grid_note,
        "mjtestbed.custom_msgs": "mjtestbed_msgs/msg/FleetStatus (VehicleStatus[]): "
        "bridge/ros2/mjtestbed_msgs",
    }
    data.update({f"mjtestbed.{k}": v for k, v in src.info.items()})
    return data


def _odometry(track, names: m.VehicleNames) -> list[bytes]:
    quat_xyzw = track.quat_wxyz[:, [1, 2, 3, 0]]
    return m.encode_odometry(
        names,
        track.stamp_ns,
        track.position_m,
        quat_xyzw,
        m.world_to_body(track.quat_wxyz, track.velocity_mps),
        m.body_rates(track.stamp_ns, track.quat_wxyz),
    )


def _fleet_topics(src: EpisodeSource, names: dict[str, m.VehicleNames]) -> tuple[list, list]:
    """One ``/tf`` and one ``/fleet/status`` per manifest with vehicles, of all those present.

    Manifests with the same vehicles are encoded together (column-wise).

    Returns:
        ``(tf, status)``: ``(stamp_ns, cdr)`` lists in manifest order.
    """
    present: list[list[str]] = [[] for _ in src.stamps_ns]
    row: dict[str, dict[int, int]] = {}
    for eid, t in src.vehicles.items():
        row[eid] = {int(k): i for i, k in enumerate(t.index)}
        for k in t.index:
            present[int(k)].append(eid)
    groups: dict[tuple[str, ...], list[int]] = {}
    for k, ids in enumerate(present):
        if ids:
            groups.setdefault(tuple(ids), []).append(k)
    tf: dict[int, bytes] = {}
    status: dict[int, bytes] = {}
    for ids, ks in groups.items():
        tracks = [src.vehicles[e] for e in ids]
        rows = [[row[e][k] for k in ks] for e in ids]

        def col(field: str, tracks=tracks, rows=rows) -> np.ndarray:
            return np.stack([getattr(t, field)[r] for t, r in zip(tracks, rows, strict=True)], 1)

        stamps = src.stamps_ns[ks]
        frames = [(names[e].odom_frame, names[e].base_frame) for e in ids]
        quat = col("quat_wxyz")[:, :, [1, 2, 3, 0]]
        tf.update(zip(ks, m.encode_tf(frames, stamps, col("position_m"), quat), strict=True))
        fleet = m.encode_fleet_status(
            [names[e] for e in ids], stamps, col("fuel_pct"), col("speed_mps"),
            col("slope_deg"), col("ammo"), col("status_code"),
        )  # fmt: skip
        status.update(zip(ks, fleet, strict=True))
    order = sorted(tf)
    return (
        [(int(src.stamps_ns[k]), tf[k]) for k in order],
        [(int(src.stamps_ns[k]), status[k]) for k in order],
    )


def write_bag(src: EpisodeSource, out: Path) -> BagReport:
    """Write ``src`` as a rosbag2 (MCAP) at ``out`` (a new folder; see :func:`export_ros2bag`)."""
    store = typestore()
    names = m.names_for(list(src.vehicles))
    report = BagReport(out, georeferenced=src.geo is not None, vehicles=list(names))
    report.custom_data = _custom_data(src, names)
    t0 = int(src.stamps_ns[0])
    # per topic: the (stamp, bytes) stream; written interleaved in time order below
    streams: list[tuple[str, str, np.ndarray, list[bytes], tuple]] = []
    grid = m.GridState(t0, src.grid.origin_m, src.grid.resolution_m, src.grid.elevation_m,
                       src.grid.classes)  # fmt: skip
    once = np.array([t0])
    streams.append(("/tf_static", TF_MESSAGE, once, [m.static_tf_cdr(list(names.values()))],
                    (_LATCHED,)))  # fmt: skip
    streams.append(("/map", OCCUPANCY_GRID, once, [m.occupancy_grid_cdr(grid)], (_LATCHED,)))
    streams.append(("/grid_map", GRID_MAP, once, [m.grid_map_cdr(grid)], (_LATCHED,)))
    tf, fleet = _fleet_topics(src, names)
    for topic, msgtype, msgs in (("/tf", TF_MESSAGE, tf), ("/fleet/status", FLEET_STATUS, fleet)):
        stamps = np.array([t for t, _ in msgs], np.int64)
        streams.append((topic, msgtype, stamps, [d for _, d in msgs], ()))
    for eid, track in src.vehicles.items():
        v = names[eid]
        streams.append((v.topic("odom"), ODOMETRY, track.stamp_ns, _odometry(track, v), ()))
        if src.geo is not None:
            lat, lon, h = src.geo.world_to_geodetic(track.position_m)  # type: ignore[attr-defined]
            fixes = m.encode_fix(v, track.stamp_ns, np.column_stack([lat, lon, h]))
            streams.append((v.topic("gps/fix"), NAV_SAT_FIX, track.stamp_ns, fixes, ()))
    for eid, cmd in src.commands.items():
        if eid not in names:
            continue
        twists = [
            m.twist_cdr(m.TwistState(float(f), float(y)))
            for f, y in zip(cmd.forward_mps, cmd.yaw_rate_rps, strict=True)
        ]
        streams.append((names[eid].topic("cmd_vel"), TWIST, cmd.stamp_ns, twists, ()))

    writer = Writer(out, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
    for key, value in report.custom_data.items():
        writer.set_custom_data(key, value)
    with writer:
        conns = [
            writer.add_connection(topic, msgtype, typestore=store, offered_qos_profiles=qos)
            for topic, msgtype, _, _, qos in streams
        ]
        # time order across topics (stable: within one stamp, topics in the order above)
        stamps = np.concatenate([s[2] for s in streams])
        which = np.concatenate([np.full(len(s[2]), i) for i, s in enumerate(streams)])
        rank = np.concatenate([np.arange(len(s[2])) for s in streams])
        order = np.lexsort((rank, which, stamps))
        datas = [s[3] for s in streams]
        write = writer.write
        for i, j, t in zip(which[order].tolist(), rank[order].tolist(), stamps[order].tolist(),
                           strict=True):  # fmt: skip
            write(conns[i], t, datas[i][j])
    report.messages = {s[0]: len(s[2]) for s in streams}
    report.types = {s[0]: s[1] for s in streams}
    return report


def _target(out: str | Path) -> Path:
    p = Path(out)
    if p.exists():
        raise ConfigError(f"--out {p} exists; a bag is a new folder (remove it or pick another)")
    if not p.parent.is_dir():
        raise ConfigError(f"--out {p}: the folder {p.parent} does not exist")
    return p


def _atomic(out: Path, make) -> object:
    """Run ``make(tmp_bag)`` in a hidden folder beside ``out``; move the bag there on success."""
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".partial", dir=out.parent))
    try:
        result = make(tmp / out.name)
        os.replace(tmp / out.name, out)
        return result
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def export_ros2bag(recording: str | Path, out: str | Path) -> BagReport:
    """Export one recording (``.rrd``) as a rosbag2 in MCAP storage.

    Args:
        recording: the episode recording (``mjtestbed episode run --record``).
        out: the bag folder to create (it must not exist).

    Returns:
        What was written (the report's ``path`` is ``out``).

    Raises:
        ConfigError: ``out`` exists, or the recording cannot be read (nothing is left behind).

    A recording cut short reads as a shorter episode: ``mjtestbed export ros2bag`` first checks
    each file with ``rerun rrd verify`` (:func:`mjtestbed.cli.replay.verify`).
    """
    target = _target(out)
    src = load_episode(recording)

    def make(tmp: Path) -> BagReport:
        report = write_bag(src, tmp)
        report.path = target
        return report

    return _atomic(target, make)  # type: ignore[return-value]


def export_run_dir(run_dir: str | Path, out: str | Path) -> list[BagReport]:
    """Export every recording ``*.rrd`` under ``run_dir`` to ``out/<relative path>/`` bags.

    All or nothing: a recording that fails leaves no folder ``out``.

    Raises:
        ConfigError: no recordings under ``run_dir``, ``out`` exists, or a recording fails.
    """
    root = Path(run_dir)
    recordings = sorted(root.rglob("*.rrd"))
    if not recordings:
        raise ConfigError(f"run folder {root} holds no .rrd recordings")
    target = _target(out)

    def make(tmp: Path) -> list[BagReport]:
        tmp.mkdir()
        reports = []
        for rec in recordings:
            rel = rec.relative_to(root).with_suffix("")
            (tmp / rel).parent.mkdir(parents=True, exist_ok=True)
            try:
                report = write_bag(load_episode(rec), tmp / rel)
            except ConfigError as exc:
                raise ConfigError(f"{exc} (no bag written for {root})") from None
            report.path = target / rel
            reports.append(report)
        return reports

    return _atomic(target, make)  # type: ignore[return-value]
