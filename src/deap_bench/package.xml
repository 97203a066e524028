<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>deap_bench</name>
  <version>0.1.0</version>
  <description>Nodes of the DEAP bench: the MCAP recorder and player, the experiment runner, the live view, the composed bench and the one-command demo.</description>
  <maintainer email="deap-bench@example.org">deap-bench maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>deap_study</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>deap_msgs</exec_depend>
  <exec_depend>deap_common</exec_depend>
  <exec_depend>deap_model</exec_depend>
  <exec_depend>deap_bag</exec_depend>
  <exec_depend>deap_analysis</exec_depend>
  <exec_depend>deap_sim</exec_depend>
  <exec_depend>deap_control</exec_depend>
  <exec_depend>deap_driver</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-zstandard</exec_depend>
  <exec_depend>python3-lz4</exec_depend>

  <exec_depend>python3-foxglove-sdk-pip</exec_depend>
  <!-- the launch files (launch/*.launch.py), for ros2 launch on a Jazzy install -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>

  <test_depend>python3-rosbags-pip</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
