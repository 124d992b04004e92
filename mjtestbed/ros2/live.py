"""The live ROS 2 bridge without ROS: a lockstep SUT that publishes CDR and obeys ``/cmd_vel``.

The rclpy node of ``bridge/ros2/mjtestbed_bridge`` is a thin shell around :class:`RosBridgeSut`:
it gives it a ``publish(topic, msgtype, cdr, latched)`` that hands the bytes to rclpy
publishers (rclpy publishes serialised messages as they are), and puts every ``/cmd_vel`` it
receives (raw, as bytes) into a :class:`CommandInbox`. The protocol itself is
:func:`mjtestbed.sut.serve.serve`, the same code that serves any Python SUT.

Each tick, on the observation for tick ``k`` (the manifest of tick ``k - 1``, time ``t``):
``/clock`` = ``t``, then ``/tf``, ``/fleet/status`` and each vehicle's odometry and
(georeferenced) fix, all stamped ``t``; then the bridge waits up to ``cmd_timeout_s`` for a
``/cmd_vel`` of the SUT's vehicle that arrived after this tick's ``/clock``, and answers with it
(with none, it holds the last one, as a ROS base controller does; zero before the first). A
stack that answers within the timeout runs in lockstep with the testbed.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

import numpy as np

from mjtestbed.ros2 import mapping as m
from mjtestbed.ros2.types import (
    CLOCK,
    FLEET_STATUS,
    GRID_MAP,
    NAV_SAT_FIX,
    OCCUPANCY_GRID,
    ODOMETRY,
    TF_MESSAGE,
)
from mjtestbed.sut.protocol import Command, MissionContext

__all__ = ["CommandInbox", "Publish", "RosBridgeSut"]

Publish = Callable[[str, str, bytes, bool], None]
"""``publish(topic, msgtype, cdr, latched)``: send one serialised message (latched: transient
local durability, for ``/tf_static``, ``/map`` and ``/grid_map``)."""

VEHICLE_KINDS = frozenset({"TRACKED_VEHICLE", "WHEELED_VEHICLE"})
_NS = 1_000_000_000


class CommandInbox:
    """The latest ``/cmd_vel`` and resupply request per vehicle namespace (thread-safe)."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._seq = 0
        self._twist: dict[str, tuple[int, m.TwistState]] = {}
        self._request: dict[str, bool] = {}

    def put_twist(self, ns: str, cdr: bytes | memoryview) -> None:
        """A ``geometry_msgs/Twist`` (CDR) arrived on ``/<ns>/cmd_vel``."""
        twist = m.twist_from_cdr(cdr)
        with self._cond:
            self._seq += 1
            self._twist[ns] = (self._seq, twist)
            self._cond.notify_all()

    def put_request(self, ns: str, request: bool) -> None:
        """A ``std_msgs/Bool`` arrived on ``/<ns>/request_resupply`` (held until changed)."""
        with self._cond:
            self._request[ns] = bool(request)

    def mark(self) -> int:
        """The arrival count now (pass it to :meth:`wait_newer`)."""
        with self._cond:
            return self._seq

    def wait_newer(self, ns: str, seq: int, timeout_s: float) -> tuple[m.TwistState, bool]:
        """The latest twist of ``ns``, waiting up to ``timeout_s`` for one newer than ``seq``.

        Returns:
            ``(twist, fresh)``: the twist (zero if none ever came) and whether it is newer.
        """
        with self._cond:
            self._cond.wait_for(lambda: self._twist.get(ns, (0, None))[0] > seq, timeout_s)
            got, twist = self._twist.get(ns, (0, m.TwistState(0.0, 0.0)))
            return twist, got > seq

    def request(self, ns: str) -> bool:
        """The resupply request of ``ns`` (False until one is published)."""
        with self._cond:
            return self._request.get(ns, False)


class RosBridgeSut:
    """A lockstep SUT that is a ROS 2 graph: state out as ROS 2 messages, ``/cmd_vel`` in.

    Args:
        publish: sends one serialised message (see :data:`Publish`).
        inbox: where the node puts the commands it receives.
        cmd_timeout_s: how long each tick waits for a fresh ``/cmd_vel``, s (keep it under the
            testbed's ``--sut-deadline``, default 1 s).
        geo: a georeference (``mjtestbed.terrain.geo.GeoReference``) for NavSatFix when the
            manifests carry none; None publishes fixes only for manifests with ``geo_origin``.
    """

    name = "ros2_bridge"

    def __init__(
        self,
        publish: Publish,
        inbox: CommandInbox,
        *,
        cmd_timeout_s: float = 0.5,
        geo: Any = None,
    ) -> None:
        self.publish = publish
        self.inbox = inbox
        self.cmd_timeout_s = float(cmd_timeout_s)
        self.geo = geo
        self._geo_cache: dict[tuple, Any] = {}
        self._names: dict[str, m.VehicleNames] = {}
        self._last: dict[str, tuple[int, np.ndarray]] = {}
        self._own = "vehicle-0"
        self.ticks = 0
        self.stale = 0  # ticks answered with a held command (no fresh /cmd_vel in time)

    # ----------------------------------------------------------------------------- episode
    def reset(self, context: MissionContext) -> None:
        """A new episode: publish the terrain (latched) and forget the previous poses."""
        self._own = context.entity_id
        self._last.clear()
        grid, _ = m.grid_state(context.heightmap, context.classes)
        self.publish("/map", OCCUPANCY_GRID, m.occupancy_grid_cdr(grid), True)
        self.publish("/grid_map", GRID_MAP, m.grid_map_cdr(grid), True)

    def _georeference(self, manifest: Any) -> Any:
        g = getattr(manifest, "geo_origin", None)
        if g is None:
            return self.geo
        key = (g.crs, g.alt_m)
        if key not in self._geo_cache:
            from mjtestbed.terrain.geo import GeoReference

            self._geo_cache[key] = GeoReference(g.crs, g.alt_m, source="manifest")
        return self._geo_cache[key]

    def observe(self, manifest: Any, telemetry: Any) -> Command:
        """Publish the manifest's state at its time, then answer with the stack's command."""
        seq = self.inbox.mark()
        stamp = round(float(manifest.sim_time_s) * _NS)
        pub = self.publish
        pub("/clock", CLOCK, m.clock_cdr(stamp), False)
        vehicles = [e for e in manifest.entities if str(e.kind) in VEHICLE_KINDS]
        new = [e.id for e in vehicles if e.id not in self._names]
        if new:
            self._names.update(m.names_for([*self._names, *new]))
            pub("/tf_static", TF_MESSAGE, m.static_tf_cdr(list(self._names.values())), True)
        if vehicles:
            self._publish_vehicles(stamp, vehicles, self._georeference(manifest))
        own = self._names.get(self._own) or m.VehicleNames(self._own, m.ros_name(self._own))
        twist, fresh = self.inbox.wait_newer(own.ns, seq, self.cmd_timeout_s)
        self.ticks += 1
        self.stale += not fresh
        return Command(twist.forward_mps, twist.yaw_rate_rps, self.inbox.request(own.ns))

    def _publish_vehicles(self, stamp: int, vehicles: list, geo: Any) -> None:
        pub = self.publish
        st = np.array([stamp])
        pos = np.array([e.position_m for e in vehicles], np.float64)
        quat = np.array([e.quat_wxyz for e in vehicles], np.float64)
        xyzw = quat[:, [1, 2, 3, 0]]
        frames = [(self._names[e.id].odom_frame, self._names[e.id].base_frame) for e in vehicles]
        pub("/tf", TF_MESSAGE, m.encode_tf(frames, st, pos[None], xyzw[None])[0], False)
        lin = m.world_to_body(quat, np.array([e.velocity_mps for e in vehicles], np.float64))
        lla = None
        if geo is not None:
            lat, lon, h = geo.world_to_geodetic(pos)
            lla = np.column_stack([lat, lon, h])
        nan = float("nan")
        fleet = m.encode_fleet_status(
            [self._names[e.id] for e in vehicles], st,
            [[e.fuel_pct for e in vehicles]],
            [[nan if e.speed_mps is None else e.speed_mps for e in vehicles]],
            [[nan if e.slope_deg is None else e.slope_deg for e in vehicles]],
            [[e.ammo for e in vehicles]], [[m.STATUS_CODES[e.status] for e in vehicles]],
        )  # fmt: skip
        pub("/fleet/status", FLEET_STATUS, fleet[0], False)
        for i, e in enumerate(vehicles):
            names = self._names[e.id]
            prev = self._last.get(e.id)
            ang = np.zeros((1, 3))
            if prev is not None:
                ang = m.body_rates(np.array([prev[0], stamp]), np.stack([prev[1], quat[i]]))[1:]
            self._last[e.id] = (stamp, quat[i])
            odom = m.encode_odometry(
                names, st, pos[i : i + 1], xyzw[i : i + 1], lin[i : i + 1], ang
            )
            pub(names.topic("odom"), ODOMETRY, odom[0], False)
            if lla is not None:
                pub(
                    names.topic("gps/fix"),
                    NAV_SAT_FIX,
                    m.encode_fix(names, st, lla[i : i + 1])[0],
                    False,
                )
