"""The message contract, without ROS: every topic's name, type and QoS, the messages' CDR bytes
(rosbags' type store), the scene messages (maze markers, transforms, odometry), the e-puck's
URDF, and the environment and socket rules that keep the graph on loopback.

It sits on the ROS-free core (tmaze_sim, tmaze_controller: the robot and the network own the
contract's sizes) and below everything that reads or writes messages: the bag reader and the
report (tmaze_analysis) as much as the nodes (tmaze_ros), so reading a bag needs no rclpy
(docs/design.md §2.1)."""
