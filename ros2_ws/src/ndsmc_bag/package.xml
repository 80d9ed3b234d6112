<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ndsmc_bag</name>
  <version>0.1.0</version>
  <description>rosbag2 MCAP bags of ndsmc without ROS: the split-part writer the recorder uses, metadata.yaml, reindex, ndsmc-bag info/reindex/verify, and reading the ndsmc topics of a bag through their layouts.</description>
  <maintainer email="maintainers@ndsmc.dev">ndsmc maintainers</maintainer>
  <license>Apache-2.0</license>
  <!-- rosbags (MCAP writer, MCAP/sqlite3 reader), mcap (statistics), mcap-ros2-support (verify):
       pip packages, pinned in requirements/base.txt. -->
  <!-- the topic layouts the reader decodes by (ndsmc_bag.bagread) -->
  <exec_depend>ndsmc_core</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-rosbags</exec_depend>
  <exec_depend>python3-mcap</exec_depend>
  <exec_depend>python3-mcap-ros2-support</exec_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
