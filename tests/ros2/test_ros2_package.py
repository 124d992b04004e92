"""The shipped ROS 2 packages hang together (they cannot be built here: no ROS 2).

What colcon and ``ros2 launch`` would trip over is checked from the files: names, the resource
marker, the entry point, the launch arguments against the node's parameters, the message
packages the node publishes against ``package.xml``, the ``.msg`` files against CMake.
"""

from __future__ import annotations

import ast
import importlib.util
import re
import xml.etree.ElementTree as ET

from mjtestbed.paths import data_dir
from mjtestbed.ros2 import types

ROS2 = data_dir("bridge") / "ros2"
BRIDGE = ROS2 / "mjtestbed_bridge"
MSGS = ROS2 / "mjtestbed_msgs"


def _xml(path):
    return ET.parse(path).getroot()


def _calls(tree: ast.AST, name: str) -> list[ast.Call]:
    return [
        n for n in ast.walk(tree)
        if isinstance(n, ast.Call) and getattr(n.func, "attr", getattr(n.func, "id", "")) == name
    ]  # fmt: skip


def test_bridge_package_names_and_layout():
    root = _xml(BRIDGE / "package.xml")
    assert root.get("format") == "3" and root.findtext("name") == BRIDGE.name
    assert root.find("export/build_type").text == "ament_python"
    assert (BRIDGE / "resource" / BRIDGE.name).is_file()
    assert (BRIDGE / BRIDGE.name / "__init__.py").is_file()
    cfg = (BRIDGE / "setup.cfg").read_text()
    assert f"$base/lib/{BRIDGE.name}" in cfg
    setup = (BRIDGE / "setup.py").read_text()
    assert f'PACKAGE = "{BRIDGE.name}"' in setup
    entry = re.search(r'"bridge = \{PACKAGE\}\.(\w+):(\w+)"', setup)
    module, func = entry.groups()
    tree = ast.parse((BRIDGE / BRIDGE.name / f"{module}.py").read_text())
    assert func in {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}


def test_launch_arguments_are_the_nodes_parameters():
    launch = ast.parse((BRIDGE / "launch" / "bridge.launch.py").read_text())
    node = ast.parse((BRIDGE / BRIDGE.name / "node.py").read_text())
    args = next(
        n.value for n in launch.body
        if isinstance(n, ast.Assign) and getattr(n.targets[0], "id", "") == "ARGS"
    )  # fmt: skip
    launch_args = {k.value for k in args.keys}
    params = {c.args[0].value for c in _calls(node, "declare_parameter")}
    assert launch_args == params == {
        "endpoint", "vehicles", "cmd_timeout_s", "origin_lat_deg", "origin_lon_deg",
        "origin_alt_m",
    }  # fmt: skip
    executable = next(k.value.value for c in _calls(launch, "Node") for k in c.keywords
                      if k.arg == "executable")  # fmt: skip
    assert f'"{executable} = ' in (BRIDGE / "setup.py").read_text()


def test_the_node_uses_only_modules_that_exist():
    node = ast.parse((BRIDGE / BRIDGE.name / "node.py").read_text())
    ours = {
        n.module for n in ast.walk(node)
        if isinstance(n, ast.ImportFrom) and n.module and n.module.startswith("mjtestbed")
    }  # fmt: skip
    assert ours == {"mjtestbed.ros2.live", "mjtestbed.sut.serve", "mjtestbed.terrain.geo"}
    for mod in ours:
        assert importlib.util.find_spec(mod) is not None


def test_package_xml_depends_on_every_message_package_published():
    depends = {e.text for e in _xml(BRIDGE / "package.xml").findall("exec_depend")}
    published = {
        getattr(types, n).split("/")[0]
        for n in (
            "ODOMETRY",
            "TF_MESSAGE",
            "NAV_SAT_FIX",
            "TWIST",
            "OCCUPANCY_GRID",
            "GRID_MAP",
            "FLEET_STATUS",
            "CLOCK",
        )
    }
    assert published | {"std_msgs", "rclpy", "launch_ros"} <= depends


def test_msgs_package_builds_every_msg_file():
    root = _xml(MSGS / "package.xml")
    assert root.findtext("name") == MSGS.name == types.VEHICLE_STATUS.split("/")[0]
    assert root.find("export/build_type").text == "ament_cmake"
    assert root.findtext("member_of_group") == "rosidl_interface_packages"
    cmake = (MSGS / "CMakeLists.txt").read_text()
    msgs = sorted(p.name for p in (MSGS / "msg").glob("*.msg"))
    assert msgs == ["FleetStatus.msg", "VehicleStatus.msg"]
    for name in msgs:
        assert f'"msg/{name}"' in cmake
    assert f"project({MSGS.name})" in cmake
