<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mhmr_lab</name>
  <version>0.1.0</version>
  <description>mhmr experiments, without ROS: the in-process batch engine, the paper's sweep and factorial studies (local pool or Dask), statistics and claims, plots and HTML reports.</description>
  <maintainer email="mhmr@example.com">mhmr developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>mhmr_common</exec_depend>
  <exec_depend>mhmr_world</exec_depend>
  <exec_depend>mhmr_agents</exec_depend>
  <exec_depend>trust_server</exec_depend>
  <exec_depend>allocator</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
