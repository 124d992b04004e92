<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mjtestbed_bridge</name>
  <version>0.1.0</version>
  <description>Live ROS 2 bridge to the mjtestbed physics testbed: joins a run over its lockstep protocol as the system under test, publishes the testbed's state (odometry, TF, fixes, status, terrain, /clock) and sends each vehicle's /cmd_vel back as its command.</description>
  <maintainer email="mjtestbed@example.invalid">mjtestbed developers</maintainer>
  <license>Apache-2.0</license>

  <!-- The message mapping is the mjtestbed Python package (pip install mjtestbed, into the
       Python that runs ROS 2): the node and `mjtestbed export ros2bag` share it. -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosidl_runtime_py</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>grid_map_msgs</exec_depend>
  <exec_depend>mjtestbed_msgs</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
