<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>deap_control</name>
  <version>0.1.0</version>
  <description>Force controllers of the DEAP bench: the paper's standard PID and its nonlinear controller.</description>
  <maintainer email="deap-bench@example.org">deap-bench maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>deap_msgs</exec_depend>
  <exec_depend>deap_common</exec_depend>
  <exec_depend>deap_model</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
