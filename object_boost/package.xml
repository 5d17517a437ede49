<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>object_boost</name>
  <version>0.1.0</version>
  <description>
    Place-aware object recognition: AlexNet classifications of object proposals re-weighted
    by p(object | place) priors derived from NYU Depth V2 and the current place posterior.
  </description>
  <maintainer email="maintainers@semantic-nav.example">Semantic navigation maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>semantic_perception</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>semantic_nav_msgs</exec_depend>
  <exec_depend>vision_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-h5py</exec_depend>
  <exec_depend>python3-torch</exec_depend>
  <exec_depend>python3-numba</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
