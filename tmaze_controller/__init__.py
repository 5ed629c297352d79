"""The paper's recurrent network, sensor preprocessing, obstacle avoidance and the controller as
a rollout policy (the controller node is tmaze_ros.nodes.controller_node)."""
