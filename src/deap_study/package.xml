<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>deap_study</name>
  <version>0.1.0</version>
  <description>Robustness studies of the force laws over film, amplifier, loop and gain errors, on Dask, and gains tuned from a bag. Pure Python, no nodes.</description>
  <maintainer email="deap-bench@example.org">deap-bench maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>deap_common</exec_depend>
  <exec_depend>deap_model</exec_depend>
  <exec_depend>deap_control</exec_depend>
  <exec_depend>deap_sim</exec_depend>
  <exec_depend>deap_driver</exec_depend>
  <exec_depend>deap_analysis</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-pyarrow-pip</exec_depend>
  <exec_depend>python3-dask-pip</exec_depend>
  <exec_depend>python3-distributed-pip</exec_depend>
  <!-- the Dask dashboard whose link sweep prints -->
  <exec_depend>python3-bokeh-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
