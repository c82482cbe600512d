<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mm_description</name>
  <version>0.1.0</version>
  <description>URDF and robot parameters of the mm mobile manipulator (Segway RMP-like skid-steer base, Schunk LWA3-like 7-DOF arm).</description>
  <maintainer email="mm-developers@example.com">mm developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
