<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>deap_sim</name>
  <version>0.1.0</version>
  <description>Simulated DEAP bench: the plant (the film model of deap_model stepped between DAC and ADC), its node, and the offline closed loop of a law on the plant.</description>
  <maintainer email="deap-bench@example.org">deap-bench maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>deap_msgs</exec_depend>
  <exec_depend>deap_common</exec_depend>
  <exec_depend>deap_model</exec_depend>
  <exec_depend>deap_control</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
