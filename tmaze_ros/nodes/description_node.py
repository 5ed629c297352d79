"""`description_node` (ROS node `tmaze_description`): the e-puck's robot model where
robot_state_publisher is not installed: its URDF latched on `robot_description` and, with
tf2_msgs, its sensor frames on a latched /tf_static (tmaze_ros.description).

Parameters (read-only)
  robot         sim: the simulator's sensor poses (ps0..ps7, camera, camera_optical, imu);
                epuck_ros2: a real e-puck's frames as its driver sends them, and the camera
                node's image frame (pipuck_image_raw), which the driver has no transform for.
  frame_prefix  before every frame id (default: the namespace's, robot1/ in /robot1, for sim;
                none for epuck_ros2, whose driver names its frames without one).

The launch file starts it beside the simulator or the real robot's controller; sim_node then
runs with `robot_description:=false`, so each frame has one publisher.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import TYPE_CHECKING

from tmaze_contract import scene
from tmaze_ros.description import publish_robot_model
from tmaze_ros.entry import node_main
from tmaze_ros.interfaces import ros
from tmaze_ros.params import descriptor
from tmaze_sim.scene import ROBOTS

if TYPE_CHECKING:
    from rclpy.parameter import Parameter

NODE_NAME = "tmaze_description"


class DescriptionNode:
    """The `tmaze_description` node; `.node` is the rclpy Node to spin."""

    def __init__(self, parameter_overrides: list[Parameter] | None = None) -> None:
        self.node = ros().Node(NODE_NAME, parameter_overrides=parameter_overrides or [])
        n = self.node
        try:
            robot = str(
                n.declare_parameter(
                    "robot",
                    "sim",
                    descriptor(f"whose frames: {' or '.join(ROBOTS)}", read_only=True),
                ).value
            )
            if robot not in ROBOTS:
                raise ValueError(f"robot must be one of {', '.join(ROBOTS)}, got {robot!r}")
            default_prefix = scene.frame_prefix(n.get_namespace()) if robot == "sim" else ""
            prefix = str(
                n.declare_parameter(
                    "frame_prefix",
                    default_prefix,
                    descriptor("before every frame id", read_only=True),
                ).value
            )
            self._publishers = publish_robot_model(n, robot, prefix)
        except Exception:
            n.destroy_node()
            raise
        tf = "and /tf_static" if len(self._publishers) > 1 else "(no tf2_msgs: no /tf_static)"
        n.get_logger().info(
            f"robot_description {tf} latched: the {robot} e-puck's frames"
            + (f" after {prefix}" if prefix else "")
        )

    def destroy(self) -> None:
        self.node.destroy_node()


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="description_node",
        description="tmaze robot model node (ROS 2 node name 'tmaze_description'): the e-puck's "
        "URDF on robot_description and its frames on /tf_static, as robot_state_publisher.",
        epilog="Everything from --ros-args on goes to ROS, e.g. --ros-args -p robot:=epuck_ros2",
    )
    p.add_argument("--robot", choices=ROBOTS, help="sets robot")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Console entry point: parse arguments, start ROS, spin until shut down."""
    return node_main(
        "description_node",
        _parser(),
        argv,
        lambda a: {"robot": a.robot},
        lambda overrides: DescriptionNode(parameter_overrides=overrides),
    )
