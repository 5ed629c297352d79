<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tmaze</name>
  <version>0.1.0</version>
  <description>Evolving recurrent-network e-puck controllers in a triple T-maze (MuJoCo + ROS 2), and analysing how they remember.</description>
  <maintainer email="maintainers@tmaze-robotics.org">tmaze maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- Every import under its rosdep key, but five that the README's "Building with colcon"
       installs with pip at the versions setup.py asks for. rosdep has keys for four of them,
       none of which gives those versions: python3-mujoco-pip installs the newest mujoco (the
       agents need exactly 4.0.1: 4.1.0 integrates the model to other trajectories),
       python3-numba is the distribution's package (Debian 12's is 0.56.4; setup.py asks for
       0.61 or later), and python3-rosbags-pip and mcap-ros2-support install any version; mcap
       itself has no key (mcap-ros2-support brings it). -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
