"""The paper's recurrent network, sensor preprocessing, obstacle avoidance, controller node."""
