"""CDR helpers shared by the message modules: rosbags' types by name, stamps, headers, templates."""

from __future__ import annotations

from typing import Any

import numpy as np

from mjtestbed.errors import ConfigError
from mjtestbed.ros2.types import typestore

__all__ = [
    "ENCAPSULATION",
    "NS",
    "deserialize",
    "fill",
    "header",
    "msg_type",
    "pose",
    "ros_time",
    "serialize",
    "stamp_of",
    "stamped",
]

ENCAPSULATION = 4
"""Bytes of the CDR little-endian header; the message body (and its alignment) follows."""
NS = 1_000_000_000


def msg_type(name: str) -> Any:
    """The ``rosbags`` class of a message type (``nav_msgs/msg/Odometry``)."""
    return typestore().types[name]


def serialize(msg: Any, msgtype: str) -> bytes:
    """``msg`` as little-endian CDR (with its 4-byte encapsulation header)."""
    return bytes(typestore().serialize_cdr(msg, msgtype))


def deserialize(data: bytes | memoryview, msgtype: str) -> Any:
    """A ``rosbags`` message from CDR bytes."""
    return typestore().deserialize_cdr(bytes(data), msgtype)


def ros_time(stamp_ns: int) -> Any:
    """A ``builtin_interfaces/Time`` of a stamp in nanoseconds."""
    sec, nsec = divmod(int(stamp_ns), NS)
    return msg_type("builtin_interfaces/msg/Time")(sec=sec, nanosec=nsec)


def stamp_of(t: Any) -> int:
    """The nanoseconds of a ``builtin_interfaces/Time``."""
    return int(t.sec) * NS + int(t.nanosec)


def header(stamp_ns: int, frame_id: str) -> Any:
    """A ``std_msgs/Header``."""
    return msg_type("std_msgs/msg/Header")(stamp=ros_time(stamp_ns), frame_id=frame_id)


def pose(xyz: Any, xyzw: Any = (0.0, 0.0, 0.0, 1.0)) -> Any:
    """A ``geometry_msgs/Pose`` (quaternion in ROS order x, y, z, w)."""
    pt = msg_type("geometry_msgs/msg/Point")(*map(float, xyz))
    return msg_type("geometry_msgs/msg/Pose")(
        pt, msg_type("geometry_msgs/msg/Quaternion")(*map(float, xyzw))
    )


def stamped(template: bytes, stamp_ns: np.ndarray) -> np.ndarray:
    """``(n, len(template))`` uint8: copies of a message that starts with a ``std_msgs/Header``,
    each with its stamp (int32 seconds, uint32 nanoseconds: the body's first 8 bytes).

    Raises:
        ConfigError: a stamp outside ROS 2 time.
    """
    ns = np.asarray(stamp_ns, np.int64)
    n = len(ns)
    if n and (ns.min() < 0 or ns.max() >= (2**31) * NS):
        raise ConfigError("a stamp lies outside ROS 2 time (0 <= t < 2^31 s)")
    buf = np.empty((n, len(template)), np.uint8)
    buf[:] = np.frombuffer(template, np.uint8)
    sec, nsec = np.divmod(ns, NS)
    buf[:, ENCAPSULATION : ENCAPSULATION + 4] = sec.astype("<i4").view(np.uint8).reshape(n, 4)
    buf[:, ENCAPSULATION + 4 : ENCAPSULATION + 8] = nsec.astype("<u4").view(np.uint8).reshape(n, 4)
    return buf


def fill(template: bytes, stamp_ns: np.ndarray, tail: np.ndarray, tail_at: int) -> list[bytes]:
    """:func:`stamped` copies of ``template`` with each row's trailing numbers written in.

    ``tail`` (``(n, k)`` float64, or already bytes as uint8) goes at ``tail_at`` bytes from the
    end of the message.
    """
    buf = stamped(template, stamp_ns)
    n = len(buf)
    raw = tail if tail.dtype == np.uint8 else np.ascontiguousarray(tail, "<f8").view(np.uint8)
    start = len(template) - tail_at
    buf[:, start : start + raw.shape[1]] = raw.reshape(n, -1)
    return [row.tobytes() for row in buf]
