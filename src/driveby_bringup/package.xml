<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>driveby_bringup</name>
  <version>0.1.0</version>
  <description>Launch files and parameter files of the drive-by graph (simulator, sensor, estimator), and a local launcher that starts the node executables as processes.</description>
  <maintainer email="maintainers@drive-by-bridge.invalid">Drive-by bridge maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>driveby_common</exec_depend>
  <exec_depend>bridge_sim</exec_depend>
  <exec_depend>vehicle_sensor</exec_depend>
  <exec_depend>modeshape_estimator</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
