"""ROS 2 output: episodes as rosbag2 (MCAP) and the message mapping the live bridge shares.

Pure Python (``rosbags`` for CDR and rosbag2; no rclpy). :mod:`~mjtestbed.ros2.mapping` turns
testbed state into ROS 2 messages and back (with :mod:`~mjtestbed.ros2.frames` for names and
REP 103/105 geometry, :mod:`~mjtestbed.ros2.grids` for the terrain, :mod:`~mjtestbed.ros2.cdr`
and :mod:`~mjtestbed.ros2.types` beneath), :mod:`~mjtestbed.ros2.source` reads a recorded
episode, :mod:`~mjtestbed.ros2.bag` writes the bag, and :mod:`~mjtestbed.ros2.live` is the
lockstep SUT inside the rclpy node of ``bridge/ros2/mjtestbed_bridge``.
"""

from mjtestbed.ros2.bag import BagReport, export_ros2bag, export_run_dir
from mjtestbed.ros2.source import EpisodeSource, load_episode

__all__ = ["BagReport", "EpisodeSource", "export_ros2bag", "export_run_dir", "load_episode"]
