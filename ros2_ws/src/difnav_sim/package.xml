<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>difnav_sim</name>
  <version>0.1.0</version>
  <description>A VLN-CE simulator: procedural indoor scenes, Embree RGB-D panoramas, navigability and geodesics, motion with collisions, R2R-CE episodes, the geodesic oracle and the VLN-CE metrics.</description>
  <maintainer email="difnav@example.org">DifNav maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- ROS: the simulator node -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>difnav_msgs</exec_depend>
  <exec_depend>difnav_common</exec_depend>

  <!-- Python libraries with a rosdep key (trimesh's is a pip key). embreex (the ray tracer) has
       none and comes from requirements.txt, as do the pinned versions of all of them. -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-shapely</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-trimesh-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
