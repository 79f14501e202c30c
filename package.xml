<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>modal_jump</name>
  <version>0.1.0</version>
  <description>
    Modal matching and nonlinear eigenmodes for compliantly actuated (series-elastic) legged robots:
    mode matching and foot placement, stance and push-off control, energy efficiency, and a
    pybullet stand-in for a planar quadruped.
  </description>
  <maintainer email="modal-jump@example.org">modal_jump developers</maintainer>
  <license>Apache-2.0</license>

  <depend>rclpy</depend>
  <depend>std_msgs</depend>
  <depend>sensor_msgs</depend>
  <depend>nav_msgs</depend>
  <depend>rosgraph_msgs</depend>
  <depend>diagnostic_msgs</depend>
  <depend>builtin_interfaces</depend>
  <depend>rcl_interfaces</depend>
  <depend>modal_jump_msgs</depend>

  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>pinocchio</exec_depend>
  <!-- rosdep keys of ros/rosdistro rosdep/python.yaml that install with pip: pybullet, and
       mcap-ros2-support (which brings the mcap library as its own dependency; mcap has no key). -->
  <exec_depend>python3-pybullet-pip</exec_depend>
  <exec_depend>mcap-ros2-support</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-ruff-pip</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
