"""Genetic algorithm (ask/tell), the fast and Ray evaluation back-ends, runs, checkpoints and
agent validation; the ROS back-end and the evolver node are tmaze_ros's."""
