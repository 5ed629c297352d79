"""Genetic algorithm (ask/tell), evaluation back-ends, checkpoints and the evolver node."""
