"""The rclpy node: ``ros2 run mjtestbed_bridge bridge --ros-args -p endpoint:=tcp://...``.

Everything but rclpy is :mod:`mjtestbed.ros2.live` (tested in mjtestbed's suite). This shell
only creates publishers on demand for the (topic, type) pairs the bridge publishes, hands them
the CDR bytes as they are (rclpy publishes serialised messages), and feeds every raw
``/<vehicle>/cmd_vel`` and ``/<vehicle>/request_resupply`` to the bridge's inbox. The
protocol runs in a thread (:func:`mjtestbed.sut.serve.serve`) while rclpy spins; when the
testbed says ``shutdown`` the node exits.
"""

from __future__ import annotations

import math
import threading

import rclpy
from geometry_msgs.msg import Twist
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosidl_runtime_py.utilities import get_message
from std_msgs.msg import Bool

from mjtestbed.ros2.live import CommandInbox, RosBridgeSut
from mjtestbed.sut.serve import serve

_LATCHED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
_STREAM = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10)


class BridgeNode(Node):
    """Publishes what :class:`RosBridgeSut` hands it; subscribes to the vehicles' commands."""

    def __init__(self) -> None:
        super().__init__("mjtestbed_bridge")
        endpoint = self.declare_parameter("endpoint", "tcp://127.0.0.1:5600").value
        vehicles = self.declare_parameter("vehicles", "vehicle_0").value
        timeout = self.declare_parameter("cmd_timeout_s", 0.5).value
        lat = self.declare_parameter("origin_lat_deg", math.nan).value
        lon = self.declare_parameter("origin_lon_deg", math.nan).value
        alt = self.declare_parameter("origin_alt_m", 0.0).value
        geo = None
        if not (math.isnan(lat) or math.isnan(lon)):
            from mjtestbed.terrain.geo import GeoReference

            geo = GeoReference.at(lat, lon, alt)
        self.inbox = CommandInbox()
        self._pubs: dict[str, object] = {}
        self._lock = threading.Lock()
        for ns in [v.strip() for v in vehicles.split(",") if v.strip()]:
            self.create_subscription(
                Twist, f"/{ns}/cmd_vel", lambda raw, ns=ns: self.inbox.put_twist(ns, raw),
                _STREAM, raw=True,
            )  # fmt: skip
            self.create_subscription(
                Bool, f"/{ns}/request_resupply",
                lambda msg, ns=ns: self.inbox.put_request(ns, msg.data), _STREAM,
            )  # fmt: skip
        self.bridge = RosBridgeSut(self.publish, self.inbox, cmd_timeout_s=timeout, geo=geo)
        self.endpoint = endpoint

    def publish(self, topic: str, msgtype: str, cdr: bytes, latched: bool) -> None:
        """Publish serialised ``cdr`` on ``topic`` (a publisher per topic, made on first use)."""
        with self._lock:
            pub = self._pubs.get(topic)
            if pub is None:
                qos = _LATCHED if latched else _STREAM
                pub = self._pubs[topic] = self.create_publisher(get_message(msgtype), topic, qos)
        pub.publish(cdr)


def main() -> None:
    """Spin the node while the lockstep protocol runs; exit when the testbed shuts down."""
    rclpy.init()
    node = BridgeNode()
    code = {}

    def run() -> None:
        code["rc"] = serve(node.bridge, node.endpoint, name=node.bridge.name)
        rclpy.try_shutdown()

    worker = threading.Thread(target=run, daemon=True)
    worker.start()
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    raise SystemExit(code.get("rc", 0))


if __name__ == "__main__":
    main()
