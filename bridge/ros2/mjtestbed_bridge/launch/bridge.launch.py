"""Start the bridge node: ros2 launch mjtestbed_bridge bridge.launch.py endpoint:=tcp://..."""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

ARGS = {
    "endpoint": ("tcp://127.0.0.1:5600", str, "the testbed's lockstep endpoint (--sut-endpoint)"),
    "vehicles": ("vehicle_0", str, "comma-separated namespaces whose /cmd_vel is read"),
    "cmd_timeout_s": ("0.5", float, "wait per tick for a fresh /cmd_vel, s (below --sut-deadline)"),
    "origin_lat_deg": ("nan", float, "map origin latitude for NavSatFix (nan: none)"),
    "origin_lon_deg": ("nan", float, "map origin longitude for NavSatFix"),
    "origin_alt_m": ("0.0", float, "height above the WGS-84 ellipsoid of world z = 0, m"),
}


def generate_launch_description() -> LaunchDescription:
    """The bridge node with its parameters as launch arguments."""
    declared = [
        DeclareLaunchArgument(name, default_value=default, description=doc)
        for name, (default, _, doc) in ARGS.items()
    ]
    params = {
        name: ParameterValue(LaunchConfiguration(name), value_type=kind)
        for name, (_, kind, _) in ARGS.items()
    }
    node = Node(
        package="mjtestbed_bridge",
        executable="bridge",
        name="mjtestbed_bridge",
        output="screen",
        parameters=[params],
    )
    return LaunchDescription([*declared, node])
