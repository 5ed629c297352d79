"""The paper's recurrent network, sensor preprocessing, obstacle avoidance and the controller node."""
