<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ndsmc</name>
  <version>0.1.0</version>
  <description>ROS 2 nodes of ndsmc: plant simulator, neural observer, controller, rosbag2 recorder and replay.</description>
  <maintainer email="maintainers@ndsmc.dev">ndsmc maintainers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>ndsmc_core</exec_depend>
  <!-- the bag layer only: the nodes do not depend on the analysis (matplotlib) -->
  <exec_depend>ndsmc_bag</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <!-- rosbags: pip package, pinned in requirements/base.txt -->
  <exec_depend>python3-rosbags</exec_depend>
  <!-- foxglove-sdk (the viewer's WebSocket server): pip package, pinned in requirements/base.txt -->
  <exec_depend>python3-foxglove-sdk</exec_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
