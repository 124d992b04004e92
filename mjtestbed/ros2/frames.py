"""Names and frames of the vehicles (REP 103 and REP 105), and the body-frame geometry."""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from mjtestbed.errors import ConfigError

__all__ = ["MAP_FRAME", "VehicleNames", "body_rates", "names_for", "ros_name", "world_to_body"]

MAP_FRAME = "map"
_NS = 1_000_000_000


def ros_name(entity_id: str) -> str:
    """A ROS 2 name token for a testbed id: ``vehicle-0`` -> ``vehicle_0``.

    Characters outside ``[A-Za-z0-9_]`` become ``_`` (repeats collapsed), and a token that
    would start with a digit gets a ``v_`` prefix.
    """
    token = re.sub(r"_+", "_", re.sub(r"[^A-Za-z0-9_]", "_", entity_id)).strip("_") or "v"
    return f"v_{token}" if token[0].isdigit() else token


@dataclass(frozen=True)
class VehicleNames:
    """The frames and topics of one vehicle.

    Attributes:
        entity_id: the testbed's id (``vehicle-0``).
        ns: its ROS namespace token (``vehicle_0``).
    """

    entity_id: str
    ns: str

    @property
    def odom_frame(self) -> str:
        """``vehicle_N/odom`` (REP 105; identical to ``map``)."""
        return f"{self.ns}/odom"

    @property
    def base_frame(self) -> str:
        """``vehicle_N/base_link`` (REP 103 body axes: x forward, y left, z up)."""
        return f"{self.ns}/base_link"

    def topic(self, leaf: str) -> str:
        """``/vehicle_N/<leaf>``: ``odom``, ``gps/fix``, ``status``, ``cmd_vel``."""
        return f"/{self.ns}/{leaf}"


def names_for(entity_ids: list[str] | tuple[str, ...]) -> dict[str, VehicleNames]:
    """The names of each vehicle, by testbed id.

    Raises:
        ConfigError: two ids map to the same ROS name.
    """
    out: dict[str, VehicleNames] = {}
    seen: dict[str, str] = {}
    for eid in entity_ids:
        ns = ros_name(eid)
        if ns in seen and seen[ns] != eid:
            raise ConfigError(
                f"entity ids {seen[ns]!r} and {eid!r} both map to the ROS name {ns!r}; "
                "ROS names keep only letters, digits and '_'"
            )
        seen[ns] = eid
        out[eid] = VehicleNames(eid, ns)
    return out


def _rotation(quat_wxyz: np.ndarray) -> np.ndarray:
    """``(n, 3, 3)`` body-to-world rotation matrices of ``(n, 4)`` unit quaternions."""
    q = np.asarray(quat_wxyz, np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def world_to_body(quat_wxyz: np.ndarray, vec_world: np.ndarray) -> np.ndarray:
    """``(n, 3)`` world (ENU) vectors in the body frames of ``(n, 4)`` quaternions [w, x, y, z]."""
    rot = _rotation(quat_wxyz)
    return np.einsum("nji,nj->ni", rot, np.asarray(vec_world, np.float64))


def body_rates(stamp_ns: np.ndarray, quat_wxyz: np.ndarray) -> np.ndarray:
    """``(n, 3)`` body angular velocity, rad/s, from consecutive orientations of one vehicle.

    The manifest carries no angular rate, so each sample gets the rotation from the previous
    sample to it (axis times angle, in the body frame) over the time between them: the mean
    rate over the last tick. The first sample (and any zero interval) gets zero.
    """
    q = np.asarray(quat_wxyz, np.float64)
    n = len(q)
    out = np.zeros((n, 3))
    if n < 2:
        return out
    a, b = q[:-1], q[1:]
    # q_rel = conj(a) * b: the increment expressed in the body frame of a
    aw, av = a[:, 0], -a[:, 1:]
    bw, bv = b[:, 0], b[:, 1:]
    rw = aw * bw - np.sum(av * bv, axis=1)
    rv = aw[:, None] * bv + bw[:, None] * av + np.cross(av, bv)
    flip = rw < 0  # the shorter way round
    rw, rv = np.where(flip, -rw, rw), np.where(flip[:, None], -rv, rv)
    s = np.linalg.norm(rv, axis=1)
    angle = 2.0 * np.arctan2(s, rw)
    axis = np.divide(rv, s[:, None], out=np.zeros_like(rv), where=s[:, None] > 0)
    dt = np.diff(np.asarray(stamp_ns, np.int64)) / _NS
    rate = np.divide(angle, dt, out=np.zeros_like(angle), where=dt > 0)
    out[1:] = axis * rate[:, None]
    return out
