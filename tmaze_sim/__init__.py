"""MuJoCo world of the triple T-maze, the task rules and batch simulation (the simulator node
that wraps them is tmaze_ros.nodes.sim_node)."""

import os

# numba would vectorise math functions with Intel's SVML, whose code is chosen for the CPU, if
# the icc_rt package were installed; trials must not depend on the CPU (tmaze_sim/libm.py). Set
# before this package first imports numba; a process that imported numba earlier keeps its own
# setting (test_numerics checks it is off).
os.environ.setdefault("NUMBA_DISABLE_INTEL_SVML", "1")
