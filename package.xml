<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>o2o_afford_ros</name>
  <version>0.1.0</version>
  <description>Object-object affordance perception node (O2O-Afford, CoRL 2021, reimplemented): per-point affordance clouds and best-pose suggestions for placement, fitting, pushing and stacking.</description>
  <maintainer email="o2o-afford-ros@example.com">o2o-afford-ros developers</maintainer>
  <license>Apache-2.0</license>

  <!-- Every package that o2o_afford_ros/, o2o_core/ and launch/ import
       (tests/ros/test_package_xml.py keeps this list and the imports in step). -->

  <!-- ROS 2 packages -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>tf2_ros</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>o2o_afford_msgs</exec_depend>

  <!-- Python packages, as rosdep keys.  No rosdep key exists for safetensors and pykdtree:
       install them with pip (requirements.txt pins them).  sim_datagen/'s simulator
       (sapien, coacd, ...) is for data generation only and not a dependency of the node. -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-torch</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-h5py</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-open3d</exec_depend>
  <exec_depend>python3-trimesh-pip</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
