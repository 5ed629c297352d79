"""MCAP bags written and read without ROS, the decoding analyses, figures and the report (the
recorder node is tmaze_ros.nodes.recorder_node)."""
