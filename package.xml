<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>apf_multi</name>
  <version>0.1.0</version>
  <description>Multi-robot artificial potential field (APF) navigation: a pure-numpy core,
    ROS 2 nodes (simulator, planner, supervisor, recorder, replay) and MCAP bag tooling.</description>
  <maintainer email="apf_multi@example.com">apf_multi maintainers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_python</buildtool_depend>

  <!-- ROS 2 runtime dependencies (rosdep keys) -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <!-- launch/apf_multi.launch.py (multi-process form on a real Jazzy install) -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>

  <!-- Python runtime dependencies that have rosdep keys (rosdistro rosdep/python.yaml) -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>

  <!-- PyPI-only dependencies: rosdistro's rosdep/python.yaml has no key for mcap,
       mcap-ros2-support or rosbags (no python3-mcap / python3-rosbags), so they are
       pip-installed from setup.py's install_requires (scripts/env.sh does
       `pip install -e .[test]`):
         mcap, mcap-ros2-support, rosbags -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-pytest-timeout</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
