<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>driveby_studies</name>
  <version>0.1.0</version>
  <description>Reproduction studies of the seed paper and beyond: simulate with bridge_sim, sense with vehicle_sensor, estimate with modeshape_estimator, score against FE modes; tables and figures.</description>
  <maintainer email="maintainers@drive-by-bridge.invalid">Drive-by bridge maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>driveby_common</exec_depend>
  <exec_depend>bridge_sim</exec_depend>
  <exec_depend>vehicle_sensor</exec_depend>
  <exec_depend>modeshape_estimator</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
