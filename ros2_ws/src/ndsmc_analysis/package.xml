<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ndsmc_analysis</name>
  <version>0.1.0</version>
  <description>Reading ndsmc rosbag2 bags without ROS: info, metrics, the paper's figures and reports.</description>
  <maintainer email="maintainers@ndsmc.dev">ndsmc maintainers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>ndsmc_core</exec_depend>
  <!-- reading and decoding the bags: ndsmc_bag.bagread -->
  <exec_depend>ndsmc_bag</exec_depend>
  <exec_depend>python3-rosbags</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <!-- ndsmc-sweep with a scheduler: chunks on a dask.distributed cluster -->
  <exec_depend>python3-distributed</exec_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
