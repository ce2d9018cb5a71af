<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dpa_bringup</name>
  <version>0.1.0</version>
  <description>DPA-ROS bring-up: the dpa command, dpa up, sweeps, the launch file, the detectors' scoreboard and the benchmarks.</description>
  <maintainer email="dpa-ros@example.com">DPA-ROS developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>dpa_msgs_py</exec_depend>
  <exec_depend>dpa_runtime</exec_depend>
  <exec_depend>dpa_sim</exec_depend>
  <exec_depend>dpa_learner</exec_depend>
  <exec_depend>dpa_detector</exec_depend>
  <exec_depend>dpa_recorder</exec_depend>
  <exec_depend>dpa_evaluator</exec_depend>
  <exec_depend>dpa_analysis</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- rosbags and mcap: pip (requirements.txt); no rosdep keys -->
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
