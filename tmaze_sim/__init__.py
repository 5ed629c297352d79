"""MuJoCo world of the triple T-maze, the task rules, batch simulation and the simulator node."""
