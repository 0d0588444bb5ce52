<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>bridge_sim</name>
  <version>0.1.0</version>
  <description>Vehicle-bridge interaction simulator: Euler-Bernoulli beam FE, sprung-mass vehicles, ISO 8608 roughness, random traffic, Newmark integration; ROS 2 node and offline bag writer.</description>
  <maintainer email="maintainers@drive-by-bridge.invalid">Drive-by bridge maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>driveby_common</exec_depend>
  <exec_depend>driveby_ros</exec_depend>
  <exec_depend>vehicle_sensor</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-numba</exec_depend>

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>ament_index_python</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
