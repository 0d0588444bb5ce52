<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>driveby_common</name>
  <version>0.1.0</version>
  <description>ROS-free code shared by every drive-by package: typed configuration dataclasses, the compiled-kernel helper, drive records and rosbag2 (MCAP / sqlite3) reading and writing.</description>
  <maintainer email="maintainers@drive-by-bridge.invalid">Drive-by bridge maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-rosbags</exec_depend>
  <exec_depend>python3-mcap</exec_depend>
  <exec_depend>python3-dask</exec_depend>
  <exec_depend>python3-distributed</exec_depend>

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
