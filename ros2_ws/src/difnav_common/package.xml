<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>difnav_common</name>
  <version>0.1.0</version>
  <description>What the DifNav simulator, navigator and robot nodes share, with nothing of the simulator or the model: the observation contract and the Panorama codec, the QoS of every stream, and SIGINT/SIGTERM handling of node processes.</description>
  <maintainer email="difnav@example.org">DifNav maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
