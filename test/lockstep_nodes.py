"""A simulator and a controller for one lockstep episode, built in a test's ROS context (the
test module has already skipped itself where rclpy is missing)."""

from __future__ import annotations

import numpy as np
from rclpy.parameter import Parameter

from tmaze_ros.nodes.controller_node import ControllerNode
from tmaze_ros.nodes.sim_node import SimNode


def lockstep_nodes(
    ros_context, genome: np.ndarray, seed: int, steps: int, task: list[Parameter] | None = None
):
    """A simulator waiting to be started on one episode, and a controller with ``genome``, both
    with the ``task`` parameters (`task`, `task_set`) given."""
    sim = SimNode(
        context=ros_context,
        parameter_overrides=[
            Parameter("trial_seed", value=seed),
            Parameter("max_steps", value=steps),
            Parameter("autostart", value=False),
            *(task or []),
        ],
    )
    ctl = ControllerNode(
        context=ros_context,
        parameter_overrides=[Parameter("genome", value=genome.tolist()), *(task or [])],
    )
    return sim, ctl
