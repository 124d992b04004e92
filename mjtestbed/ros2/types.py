"""The ROS 2 message types a bag or the live bridge uses: Humble's, grid_map's and ours.

The standard types come from ``rosbags``' ROS 2 Humble store. Two packages are not in it and
are registered from ``.msg`` text: ``grid_map_msgs`` (GridMap and GridMapInfo, ROS 2 layout,
as released for Humble by ANYbotics' grid_map 2.x; the field list is the wire contract and is
restated here) and ``mjtestbed_msgs`` (our ``VehicleStatus`` and ``FleetStatus``, read from the
ament package shipped in ``bridge/ros2/mjtestbed_msgs/msg/``).
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from mjtestbed.paths import data_dir

__all__ = [
    "CLOCK",
    "FLEET_STATUS",
    "GRID_MAP",
    "NAV_SAT_FIX",
    "OCCUPANCY_GRID",
    "ODOMETRY",
    "TF_MESSAGE",
    "TWIST",
    "VEHICLE_STATUS",
    "msgs_dir",
    "typestore",
]

ODOMETRY = "nav_msgs/msg/Odometry"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
NAV_SAT_FIX = "sensor_msgs/msg/NavSatFix"
TWIST = "geometry_msgs/msg/Twist"
OCCUPANCY_GRID = "nav_msgs/msg/OccupancyGrid"
GRID_MAP = "grid_map_msgs/msg/GridMap"
VEHICLE_STATUS = "mjtestbed_msgs/msg/VehicleStatus"
FLEET_STATUS = "mjtestbed_msgs/msg/FleetStatus"
CLOCK = "rosgraph_msgs/msg/Clock"

# grid_map_msgs for ROS 2: a map's geometry (cell size, extent, pose of its centre) ...
_GRID_MAP_INFO = """
float64 resolution
float64 length_x
float64 length_y
geometry_msgs/Pose pose
"""
# ... and its layers, each a column-major Float32MultiArray over the same cells
_GRID_MAP = """
std_msgs/Header header
grid_map_msgs/GridMapInfo info
string[] layers
string[] basic_layers
std_msgs/Float32MultiArray[] data
uint16 outer_start_index
uint16 inner_start_index
"""


def msgs_dir() -> Path:
    """The ``msg/`` folder of the shipped ``mjtestbed_msgs`` ament package."""
    return data_dir("bridge") / "ros2" / "mjtestbed_msgs" / "msg"


@cache
def typestore() -> Typestore:
    """Humble's types plus ``grid_map_msgs`` and ``mjtestbed_msgs`` (built once, shared)."""
    store = get_typestore(Stores.ROS2_HUMBLE)
    types = {}
    types.update(get_types_from_msg(_GRID_MAP_INFO, "grid_map_msgs/msg/GridMapInfo"))
    types.update(get_types_from_msg(_GRID_MAP, GRID_MAP))
    for path in sorted(msgs_dir().glob("*.msg")):
        types.update(
            get_types_from_msg(path.read_text(encoding="utf-8"), f"mjtestbed_msgs/msg/{path.stem}")
        )
    store.register(types)
    return store
