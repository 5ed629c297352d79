"""The ROS floor: what every tmaze node shares. The console entry point and the environment
defaults applied before rclpy loads, the callback guard, parameter descriptors, rclpy and the
interface types (imported on first use), the topic contract and the scene messages' CDR.

It sits on the ROS-free core (tmaze_sim, tmaze_controller: the robot and the network own the
contract's sizes) and below every node (docs/design.md §2.1)."""
