<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dpa_analysis</name>
  <version>0.1.0</version>
  <description>Offline analysis of recorded DPA runs: bag reading, metrics, report, plots (no ROS graph).</description>
  <maintainer email="dpa-ros@example.com">DPA-ROS developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>dpa_msgs_py</exec_depend>
  <exec_depend>dpa_runtime</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- rosbags and mcap: pip (requirements.txt); no rosdep keys -->
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
