<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dpa_runtime</name>
  <version>0.1.0</version>
  <description>What every DPA-ROS process runs on: the nodes' main loop and stop signals, the lockstep endpoint, float-kernel control, atomic files and run.json.</description>
  <maintainer email="dpa-ros@example.com">DPA-ROS developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>dpa_msgs_py</exec_depend>
  <exec_depend>rclpy</exec_depend>  <!-- node_main and lockstep only -->
  <exec_depend>python3-torch</exec_depend>  <!-- float_kernels only, imported when used -->
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
