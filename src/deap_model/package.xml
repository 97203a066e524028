<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>deap_model</name>
  <version>0.1.0</version>
  <description>The DEAP film model of the paper (Eqs. 1-9, 12-14, 20): physics, parameters and the identified-model file. numpy and scipy only, no ROS.</description>
  <maintainer email="deap-bench@example.org">deap-bench maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>deap_common</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
