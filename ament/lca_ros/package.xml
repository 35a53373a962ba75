<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>lca_ros</name>
  <version>0.1.0</version>
  <description>Optimal control as a layered control architecture: ADMM planner, tracker and dual layers and a simulated plant as rclpy nodes.</description>
  <maintainer email="dev@lca-ros.invalid">lca_ros developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>lca_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- jax, cvxpy, clarabel, pyscipopt, rosbags: pip install them into the workspace's Python (no rosdep keys) -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
