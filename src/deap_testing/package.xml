<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>deap_testing</name>
  <version>0.1.0</version>
  <description>What the tests of the DEAP bench share: the ROS graph and simulated-bench fixtures, the board's test vectors and firmware builds, the laws of the shipped configuration. Used by tests/ and src/*/test/; not needed to run a bench.</description>
  <maintainer email="deap-bench@example.org">deap-bench maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>deap_msgs</exec_depend>
  <exec_depend>deap_common</exec_depend>
  <exec_depend>deap_model</exec_depend>
  <exec_depend>deap_control</exec_depend>
  <exec_depend>deap_driver</exec_depend>
  <exec_depend>deap_sim</exec_depend>
  <exec_depend>deap_bench</exec_depend>
  <exec_depend>python3-pytest</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
