<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mhmr_common</name>
  <version>0.1.0</version>
  <description>Pure-Python pieces shared by every mhmr package: the lockstep step protocol, seeded randomness, configuration loading and validation, ROS names and environment.</description>
  <maintainer email="mhmr@example.com">mhmr developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
