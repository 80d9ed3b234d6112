<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ndsmc_core</name>
  <version>0.1.0</version>
  <description>Neural-observer sliding mode control (SMC, DSMC, DSMC-LTRO) as a pure Python library: plants, neural observer, controllers, parameters, metrics and an offline simulator. No ROS import.</description>
  <maintainer email="maintainers@ndsmc.dev">ndsmc maintainers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-control</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
