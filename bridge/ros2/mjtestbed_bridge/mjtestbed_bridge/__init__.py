"""mjtestbed_bridge: the rclpy shell around :class:`mjtestbed.ros2.live.RosBridgeSut`."""
