"""The paper's recurrent network, sensor preprocessing, obstacle avoidance, the controller as a
rollout policy, controller node."""
