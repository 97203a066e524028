<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>deap_analysis</name>
  <version>0.1.0</version>
  <description>Analysis of DEAP bench runs: metrics, spectra, identification, reports, the paper comparison and the offline law comparison. Pure Python, no nodes.</description>
  <maintainer email="deap-bench@example.org">deap-bench maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>deap_common</exec_depend>
  <exec_depend>deap_model</exec_depend>
  <exec_depend>deap_bag</exec_depend>
  <exec_depend>deap_control</exec_depend>
  <exec_depend>deap_sim</exec_depend>
  <exec_depend>deap_driver</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
