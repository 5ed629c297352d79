"""The ROS layer: every line that imports rclpy. The nodes (`nodes/`: simulator, controller,
evolver, recorder), the evolver's ROS back-end and its benchmark, the in-process graph of
`tmaze up`, bag replay and the doctor's DDS checks, with what the nodes share: the console entry
point, the callback guard, parameter descriptors, namesake detection and rclpy and the interface
types (imported on first use).

It sits above every ROS-free package, whose algorithms the nodes only wrap, and below the
command line (docs/design.md §2.1)."""
