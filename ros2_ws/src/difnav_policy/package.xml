<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>difnav_policy</name>
  <version>0.1.0</version>
  <description>The DifNav policy: panorama, instruction and history encoders, cross-modal state encoder, conditional U-Net diffusion head with a DDPM sampler, distance head; training from rosbags, DAgger, evaluation, and the navigator and dagger_expert nodes.</description>
  <maintainer email="difnav@example.org">DifNav maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>difnav_msgs</exec_depend>
  <exec_depend>difnav_sim</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
