"""Testbed state <-> ROS 2 messages as CDR bytes (no rclpy; ``rosbags`` is the reference).

One mapping serves the bag exporter and the live bridge node, so a topic carries the same bytes
in both. This module holds the per-vehicle messages (Odometry, TF, NavSatFix, VehicleStatus),
the Twist command and the Clock, and re-exports the names and frames
(:mod:`~mjtestbed.ros2.frames`) and the terrain grids (:mod:`~mjtestbed.ros2.grids`), so that
``mapping`` is the whole of it.

The messages that come once per vehicle per tick (Odometry, NavSatFix; TF and FleetStatus once
per tick for all) have a fixed layout for a given set of frames, so they are encoded column-wise:
``rosbags`` serialises one template message, and numpy writes the stamps and numbers of every
tick into copies of it at the byte offsets the template fixes. ``tests/ros2`` proves the bytes
equal ``rosbags``' own ``serialize_cdr`` of the same messages. Every ``*_cdr`` function has its
``*_from_cdr`` inverse, which decodes with ``rosbags``; the round trip is exact.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from mjtestbed.enums import OperationalStatus
from mjtestbed.errors import ConfigError
from mjtestbed.ros2.cdr import (
    ENCAPSULATION,
    NS,
    deserialize,
    fill,
    header,
    msg_type,
    pose,
    ros_time,
    serialize,
    stamp_of,
    stamped,
)
from mjtestbed.ros2.frames import (
    MAP_FRAME,
    VehicleNames,
    body_rates,
    names_for,
    ros_name,
    world_to_body,
)
from mjtestbed.ros2.grids import (
    FREE,
    GRID_LAYERS,
    OCCUPIED,
    UNKNOWN,
    GridState,
    grid_map_cdr,
    grid_map_from_cdr,
    grid_state,
    occupancy_from_cdr,
    occupancy_grid_cdr,
)
from mjtestbed.ros2.types import (
    CLOCK,
    FLEET_STATUS,
    NAV_SAT_FIX,
    ODOMETRY,
    TF_MESSAGE,
    TWIST,
    VEHICLE_STATUS,
)

__all__ = [
    "FREE",
    "GRID_LAYERS",
    "MAP_FRAME",
    "OCCUPIED",
    "STATUS_CODES",
    "UNKNOWN",
    "FixState",
    "GridState",
    "OdometryState",
    "StatusState",
    "TwistState",
    "VehicleNames",
    "body_rates",
    "clock_cdr",
    "encode_fix",
    "encode_fleet_status",
    "encode_odometry",
    "encode_tf",
    "fix_cdr",
    "fix_from_cdr",
    "fleet_status_cdr",
    "fleet_status_from_cdr",
    "grid_map_cdr",
    "grid_map_from_cdr",
    "grid_state",
    "names_for",
    "occupancy_from_cdr",
    "occupancy_grid_cdr",
    "odometry_cdr",
    "odometry_from_cdr",
    "ros_name",
    "static_tf_cdr",
    "status_cdr",
    "status_from_cdr",
    "tf_cdr",
    "tf_from_cdr",
    "twist_cdr",
    "twist_from_cdr",
    "world_to_body",
]

STATUS_CODES: dict[OperationalStatus, int] = {
    OperationalStatus.NOMINAL: 0,
    OperationalStatus.CRITICAL: 1,
    OperationalStatus.RESUPPLYING: 2,
    OperationalStatus.DISABLED: 3,
}
"""``mjtestbed_msgs/VehicleStatus.status`` codes (the constants of its ``.msg``)."""


# --------------------------------------------------------------------------- Odometry
@dataclass(frozen=True)
class OdometryState:
    """One ``nav_msgs/Odometry`` in testbed terms (all float64, so a round trip is exact).

    Attributes:
        stamp_ns: simulation time, ns.
        frame_id: the pose's frame (``vehicle_N/odom``).
        child_frame_id: the twist's frame (``vehicle_N/base_link``).
        position_m: ``(x, y, z)`` ENU, m.
        quat_xyzw: orientation body-to-ENU, ROS order ``(x, y, z, w)``.
        linear_mps: velocity in the body frame, m/s.
        angular_rps: angular velocity in the body frame, rad/s.
    """

    stamp_ns: int
    frame_id: str
    child_frame_id: str
    position_m: tuple[float, float, float]
    quat_xyzw: tuple[float, float, float, float]
    linear_mps: tuple[float, float, float]
    angular_rps: tuple[float, float, float]


def _odometry_msg(s: OdometryState) -> Any:
    vec = msg_type("geometry_msgs/msg/Vector3")
    cov = np.zeros(36)  # ground truth: known exactly
    return msg_type(ODOMETRY)(
        header=header(s.stamp_ns, s.frame_id),
        child_frame_id=s.child_frame_id,
        pose=msg_type("geometry_msgs/msg/PoseWithCovariance")(pose(s.position_m, s.quat_xyzw), cov),
        twist=msg_type("geometry_msgs/msg/TwistWithCovariance")(
            msg_type("geometry_msgs/msg/Twist")(vec(*s.linear_mps), vec(*s.angular_rps)), cov
        ),
    )


def encode_odometry(
    names: VehicleNames,
    stamp_ns: np.ndarray,
    position_m: np.ndarray,
    quat_xyzw: np.ndarray,
    linear_mps: np.ndarray,
    angular_rps: np.ndarray,
) -> list[bytes]:
    """The Odometry CDR of every sample of one vehicle (arrays ``(n,)``, ``(n, 3|4)``)."""
    template = serialize(
        _odometry_msg(
            OdometryState(
                0,
                names.odom_frame,
                names.base_frame,
                (0.0,) * 3,
                (0.0,) * 4,
                (0.0,) * 3,
                (0.0,) * 3,
            )
        ),
        ODOMETRY,
    )
    n = len(stamp_ns)
    # the message ends with pose (7), its covariance (36), twist (6), its covariance (36)
    tail = np.zeros((n, 85))
    tail[:, 0:3] = position_m
    tail[:, 3:7] = quat_xyzw
    tail[:, 43:46] = linear_mps
    tail[:, 46:49] = angular_rps
    return fill(template, stamp_ns, tail, 85 * 8)


def odometry_cdr(s: OdometryState) -> bytes:
    """One Odometry as CDR, serialised by ``rosbags`` (what :func:`encode_odometry` equals)."""
    return serialize(_odometry_msg(s), ODOMETRY)


def odometry_from_cdr(data: bytes | memoryview) -> OdometryState:
    """Decode an Odometry."""
    m = deserialize(data, ODOMETRY)
    p, q, tw = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist
    return OdometryState(
        stamp_of(m.header.stamp),
        m.header.frame_id,
        m.child_frame_id,
        (p.x, p.y, p.z),
        (q.x, q.y, q.z, q.w),
        (tw.linear.x, tw.linear.y, tw.linear.z),
        (tw.angular.x, tw.angular.y, tw.angular.z),
    )


# --------------------------------------------------------------------------- TF
def _transform(stamp_ns: int, parent: str, child: str, xyz: Any, xyzw: Any) -> Any:
    return msg_type("geometry_msgs/msg/TransformStamped")(
        header=header(stamp_ns, parent),
        child_frame_id=child,
        transform=msg_type("geometry_msgs/msg/Transform")(
            msg_type("geometry_msgs/msg/Vector3")(*map(float, xyz)),
            msg_type("geometry_msgs/msg/Quaternion")(*map(float, xyzw)),
        ),
    )


def tf_cdr(
    stamp_ns: int, frames: list[tuple[str, str]], position_m: np.ndarray, quat_xyzw: np.ndarray
) -> bytes:
    """A TFMessage of ``parent -> child`` transforms at one stamp (``(n, 3)``, ``(n, 4)``)."""
    msg = msg_type(TF_MESSAGE)(
        transforms=[
            _transform(stamp_ns, parent, child, p, q)
            for (parent, child), p, q in zip(frames, position_m, quat_xyzw, strict=True)
        ]
    )
    return serialize(msg, TF_MESSAGE)


def _tf_offsets(frames: list[tuple[str, str]]) -> tuple[np.ndarray, np.ndarray, int]:
    """Body offsets of each transform's stamp and of its 7 float64s in a TFMessage, and its size.

    CDR (XCDR1): a value is aligned to its own size from the start of the body; a string is a
    uint32 length (with the NUL) and its bytes.
    """
    stamps, floats = [], []
    pos = 4  # the sequence's uint32 length
    for parent, child in frames:
        pos = -(-pos // 4) * 4
        stamps.append(pos)
        pos += 8 + 4 + len(parent.encode()) + 1
        pos = -(-pos // 4) * 4 + 4 + len(child.encode()) + 1
        pos = -(-pos // 8) * 8
        floats.append(pos)
        pos += 7 * 8
    return np.array(stamps, np.int64), np.array(floats, np.int64), pos


def encode_tf(
    frames: list[tuple[str, str]],
    stamp_ns: np.ndarray,
    position_m: np.ndarray,
    quat_xyzw: np.ndarray,
) -> list[bytes]:
    """TFMessages of the same ``parent -> child`` transforms at many stamps, one per stamp.

    Args:
        frames: ``n`` ``(parent, child)`` frame pairs.
        stamp_ns: ``(T,)`` stamps (every transform of a message has its message's stamp).
        position_m: ``(T, n, 3)`` translations.
        quat_xyzw: ``(T, n, 4)`` rotations.
    """
    n_msgs, n = len(stamp_ns), len(frames)
    template = tf_cdr(0, frames, np.zeros((n, 3)), np.zeros((n, 4)))
    st_off, fl_off, size = _tf_offsets(frames)
    if size + ENCAPSULATION != len(template):  # the layout above is not what rosbags wrote
        raise AssertionError(f"TFMessage layout: {size + ENCAPSULATION} != {len(template)}")
    buf = np.empty((n_msgs, len(template)), np.uint8)
    buf[:] = np.frombuffer(template, np.uint8)
    sec, nsec = np.divmod(np.asarray(stamp_ns, np.int64), NS)
    stamp = np.empty((n_msgs, 2), "<u4")
    stamp[:, 0], stamp[:, 1] = sec, nsec
    stamp_b = np.repeat(stamp.view(np.uint8)[:, None, :], n, axis=1)  # (T, n, 8)
    cols = ENCAPSULATION + st_off[:, None] + np.arange(8)
    buf[:, cols] = stamp_b
    vals = np.concatenate([position_m, quat_xyzw], axis=2).astype("<f8")  # (T, n, 7)
    cols = ENCAPSULATION + fl_off[:, None] + np.arange(56)
    buf[:, cols] = vals.view(np.uint8).reshape(n_msgs, n, 56)
    return [row.tobytes() for row in buf]


def static_tf_cdr(names: list[VehicleNames]) -> bytes:
    """``/tf_static``: ``map -> vehicle_N/odom``, the identity, for every vehicle (stamp 0)."""
    n = len(names)
    frames = [(MAP_FRAME, v.odom_frame) for v in names]
    quat = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    return tf_cdr(0, frames, np.zeros((n, 3)), quat)


def tf_from_cdr(data: bytes | memoryview) -> list[tuple[int, str, str, tuple, tuple]]:
    """Decode a TFMessage: ``(stamp_ns, parent, child, xyz, xyzw)`` per transform."""
    out = []
    for t in deserialize(data, TF_MESSAGE).transforms:
        v, q = t.transform.translation, t.transform.rotation
        out.append(
            (
                stamp_of(t.header.stamp),
                t.header.frame_id,
                t.child_frame_id,
                (v.x, v.y, v.z),
                (q.x, q.y, q.z, q.w),
            )
        )
    return out


# --------------------------------------------------------------------------- NavSatFix
@dataclass(frozen=True)
class FixState:
    """One ``sensor_msgs/NavSatFix``: WGS-84 latitude, longitude (deg), ellipsoidal height (m).

    A ground-truth fix: status ``STATUS_FIX``, service ``SERVICE_GPS``, covariance known (0).
    """

    stamp_ns: int
    frame_id: str
    lat_deg: float
    lon_deg: float
    alt_m: float


def _fix_msg(s: FixState) -> Any:
    fix_t = msg_type(NAV_SAT_FIX)
    status_t = msg_type("sensor_msgs/msg/NavSatStatus")
    return fix_t(
        header=header(s.stamp_ns, s.frame_id),
        status=status_t(status=status_t.STATUS_FIX, service=status_t.SERVICE_GPS),
        latitude=float(s.lat_deg),
        longitude=float(s.lon_deg),
        altitude=float(s.alt_m),
        position_covariance=np.zeros(9),
        position_covariance_type=fix_t.COVARIANCE_TYPE_KNOWN,
    )


def encode_fix(names: VehicleNames, stamp_ns: np.ndarray, lla: np.ndarray) -> list[bytes]:
    """The NavSatFix CDR of every sample of one vehicle (``lla``: ``(n, 3)`` lat, lon, h)."""
    template = serialize(_fix_msg(FixState(0, names.base_frame, 0.0, 0.0, 0.0)), NAV_SAT_FIX)
    tail = np.zeros((len(stamp_ns), 12))  # lat, lon, alt, covariance (9); then the uint8 type
    tail[:, :3] = lla
    return fill(template, stamp_ns, tail, 12 * 8 + 1)


def fix_cdr(s: FixState) -> bytes:
    """One NavSatFix as CDR, serialised by ``rosbags``."""
    return serialize(_fix_msg(s), NAV_SAT_FIX)


def fix_from_cdr(data: bytes | memoryview) -> FixState:
    """Decode a NavSatFix."""
    m = deserialize(data, NAV_SAT_FIX)
    return FixState(
        stamp_of(m.header.stamp), m.header.frame_id, m.latitude, m.longitude, m.altitude
    )


# --------------------------------------------------------------------------- VehicleStatus
@dataclass(frozen=True)
class StatusState:
    """One ``mjtestbed_msgs/VehicleStatus`` (speed/slope None where the manifest had none)."""

    stamp_ns: int
    frame_id: str
    entity_id: str
    fuel_pct: float
    speed_mps: float | None
    slope_deg: float | None
    ammo: int
    status: OperationalStatus


def _status_msg(s: StatusState) -> Any:
    return msg_type(VEHICLE_STATUS)(
        header=header(s.stamp_ns, s.frame_id),
        entity_id=s.entity_id,
        fuel_pct=float(s.fuel_pct),
        speed_mps=float("nan") if s.speed_mps is None else float(s.speed_mps),
        slope_deg=float("nan") if s.slope_deg is None else float(s.slope_deg),
        ammo=int(s.ammo),
        status=STATUS_CODES[OperationalStatus(s.status)],
    )


def status_cdr(s: StatusState) -> bytes:
    """One VehicleStatus as CDR, serialised by ``rosbags``."""
    return serialize(_status_msg(s), VEHICLE_STATUS)


def fleet_status_cdr(stamp_ns: int, vehicles: list[StatusState]) -> bytes:
    """A FleetStatus (stamp, frame ``map``) as CDR, serialised by ``rosbags``."""
    msg = msg_type(FLEET_STATUS)(
        header=header(stamp_ns, MAP_FRAME), vehicles=[_status_msg(v) for v in vehicles]
    )
    return serialize(msg, FLEET_STATUS)


def _fleet_offsets(names: list[VehicleNames]) -> tuple[np.ndarray, np.ndarray, int]:
    """Body offsets of each VehicleStatus's stamp and of its three float64s, and the size.

    CDR (XCDR1): a value is aligned to its own size from the start of the body; a string is a
    uint32 length (with the NUL) and its bytes.
    """
    pos = 8 + 4 + len(MAP_FRAME) + 1  # the fleet's stamp and frame_id
    pos = -(-pos // 4) * 4 + 4  # the sequence's uint32 length
    stamps, floats = [], []
    for v in names:
        pos = -(-pos // 4) * 4
        stamps.append(pos)
        pos += 8 + 4 + len(v.base_frame.encode()) + 1
        pos = -(-pos // 4) * 4 + 4 + len(v.entity_id.encode()) + 1
        pos = -(-pos // 8) * 8
        floats.append(pos)
        pos += 3 * 8 + 4 + 1  # fuel, speed, slope; ammo (uint32); status (uint8)
    return np.array(stamps, np.int64), np.array(floats, np.int64), pos


def encode_fleet_status(
    names: list[VehicleNames],
    stamp_ns: np.ndarray,
    fuel_pct: np.ndarray,
    speed_mps: np.ndarray,
    slope_deg: np.ndarray,
    ammo: np.ndarray,
    status_code: np.ndarray,
) -> list[bytes]:
    """FleetStatus messages of the same vehicles at many stamps, one per stamp.

    Args:
        names: the ``n`` vehicles, in message order.
        stamp_ns: ``(T,)`` stamps (the fleet's and each vehicle's).
        fuel_pct, speed_mps, slope_deg: ``(T, n)`` float64 (NaN speed/slope: not reported).
        ammo: ``(T, n)`` integers in uint32's range.
        status_code: ``(T, n)`` :data:`STATUS_CODES`.

    Raises:
        ConfigError: ammunition outside ``VehicleStatus.ammo``'s uint32 range.
    """
    ammo = np.asarray(ammo, np.int64)
    if ammo.size and (ammo.min() < 0 or ammo.max() >= 2**32):
        raise ConfigError("ammo outside VehicleStatus.ammo's uint32 range [0, 2^32)")
    n_msgs, n = len(stamp_ns), len(names)
    zero = [StatusState(0, v.base_frame, v.entity_id, 0.0, 0.0, 0.0, 0, OperationalStatus.NOMINAL)
            for v in names]  # fmt: skip
    template = fleet_status_cdr(0, zero)
    st_off, fl_off, size = _fleet_offsets(names)
    if size + ENCAPSULATION != len(template):  # the layout above is not what rosbags wrote
        raise AssertionError(f"FleetStatus layout: {size + ENCAPSULATION} != {len(template)}")
    ns = np.asarray(stamp_ns, np.int64)
    buf = stamped(template, ns)  # the fleet's own stamp
    stamp = np.empty((n_msgs, 2), "<u4")
    stamp[:, 0], stamp[:, 1] = np.divmod(ns, NS)
    buf[:, ENCAPSULATION + st_off[:, None] + np.arange(8)] = np.repeat(
        stamp.view(np.uint8)[:, None, :], n, axis=1
    )
    payload = np.empty((n_msgs, n, 29), np.uint8)
    floats = np.stack([fuel_pct, speed_mps, slope_deg], axis=2).astype("<f8")
    payload[:, :, :24] = floats.view(np.uint8).reshape(n_msgs, n, 24)
    payload[:, :, 24:28] = ammo.astype("<u4").view(np.uint8).reshape(n_msgs, n, 4)
    payload[:, :, 28] = np.asarray(status_code, np.uint8)
    buf[:, ENCAPSULATION + fl_off[:, None] + np.arange(29)] = payload
    return [row.tobytes() for row in buf]


_STATUS_BY_CODE = {v: k for k, v in STATUS_CODES.items()}


def _status_state(m: Any) -> StatusState:
    return StatusState(
        stamp_of(m.header.stamp),
        m.header.frame_id,
        m.entity_id,
        m.fuel_pct,
        None if np.isnan(m.speed_mps) else m.speed_mps,
        None if np.isnan(m.slope_deg) else m.slope_deg,
        int(m.ammo),
        _STATUS_BY_CODE[int(m.status)],
    )


def status_from_cdr(data: bytes | memoryview) -> StatusState:
    """Decode a VehicleStatus."""
    return _status_state(deserialize(data, VEHICLE_STATUS))


def fleet_status_from_cdr(data: bytes | memoryview) -> tuple[int, list[StatusState]]:
    """Decode a FleetStatus: its stamp and each vehicle's status."""
    m = deserialize(data, FLEET_STATUS)
    return stamp_of(m.header.stamp), [_status_state(v) for v in m.vehicles]


# --------------------------------------------------------------------------- Twist
@dataclass(frozen=True)
class TwistState:
    """A ``geometry_msgs/Twist`` command: forward speed (m/s), yaw rate (rad/s, CCW about +z).

    The testbed's vehicles take these two; the other four components are carried as given
    (the testbed ignores them).
    """

    forward_mps: float
    yaw_rate_rps: float
    lateral_mps: float = 0.0
    vertical_mps: float = 0.0
    roll_rate_rps: float = 0.0
    pitch_rate_rps: float = 0.0


def twist_cdr(s: TwistState) -> bytes:
    """One Twist as CDR."""
    vec = msg_type("geometry_msgs/msg/Vector3")
    msg = msg_type(TWIST)(
        vec(float(s.forward_mps), float(s.lateral_mps), float(s.vertical_mps)),
        vec(float(s.roll_rate_rps), float(s.pitch_rate_rps), float(s.yaw_rate_rps)),
    )
    return serialize(msg, TWIST)


def twist_from_cdr(data: bytes | memoryview) -> TwistState:
    """Decode a Twist (e.g. a ``/cmd_vel`` message)."""
    m = deserialize(data, TWIST)
    lin, ang = m.linear, m.angular
    return TwistState(lin.x, ang.z, lin.y, lin.z, ang.x, ang.y)


# --------------------------------------------------------------------------- Clock
def clock_cdr(stamp_ns: int) -> bytes:
    """A ``rosgraph_msgs/Clock`` (``/clock``, what ``use_sim_time`` nodes follow)."""
    return serialize(msg_type(CLOCK)(clock=ros_time(stamp_ns)), CLOCK)
