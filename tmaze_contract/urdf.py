"""The e-puck as a URDF, for `robot_description` (RViz's RobotModel, Foxglove's 3-D panel).

Made from the same poses as /tf_static (tmaze_sim.scene.robot_transforms): base_link, a body
cylinder with its wheels, and one fixed joint per sensor frame (the simulator's ps0..ps7,
camera, camera_optical, imu; or a real robot's, as the epuck_ros2 driver names them), every
frame after ``prefix`` as sim_node's `frame_prefix` sets it. All
joints are fixed (the wheels are drawn on the body), so the frames need no joint_states: where
robot_state_publisher runs it publishes /tf_static from this, and where it does not, the same
transforms come from sim_node or the bag.
"""

from __future__ import annotations

import math
from xml.sax.saxutils import quoteattr

from tmaze_sim import robot
from tmaze_sim.scene import BASE_FRAME, Transform, robot_transforms

BODY_HEIGHT = 0.05  # m: the e-puck's shell, drawn from the floor up
ROBOT_NAME = "epuck"


def rpy(quaternion: tuple[float, float, float, float]) -> tuple[float, float, float]:
    """Roll, pitch, yaw (URDF's fixed-axis x-y-z) of a unit quaternion (x, y, z, w)."""
    x, y, z, w = quaternion
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def _numbers(values: tuple[float, ...]) -> str:
    return " ".join(f"{v:.9g}" for v in values)


def _joint(tf: Transform, prefix: str) -> str:
    return (
        f'  <link name="{prefix}{tf.child}"/>\n'
        f'  <joint name="{prefix}{tf.child}_joint" type="fixed">\n'
        f'    <parent link="{prefix}{tf.parent}"/>\n'
        f'    <child link="{prefix}{tf.child}"/>\n'
        f'    <origin xyz="{_numbers(tf.translation)}" rpy="{_numbers(rpy(tf.rotation))}"/>\n'
        "  </joint>\n"
    )


def epuck_urdf(prefix: str = "", frames: str = "sim") -> str:
    """The URDF text of the e-puck, its frames those of ``frames`` (tmaze_sim.scene.ROBOTS: the
    simulator's sensor poses, or the epuck_ros2 driver's frames) after ``prefix``."""
    wheel_z = robot.WHEEL_RADIUS
    wheels = "".join(
        "    <visual>\n"
        f'      <origin xyz="0 {side * robot.AXLE_LENGTH / 2:.9g} {wheel_z:.9g}" '
        f'rpy="{math.pi / 2:.9g} 0 0"/>\n'
        f'      <geometry><cylinder radius="{robot.WHEEL_RADIUS:.9g}" length="0.003"/></geometry>\n'
        '      <material name="wheel"><color rgba="0.1 0.1 0.1 1"/></material>\n'
        "    </visual>\n"
        for side in (1, -1)
    )
    body = (
        f'  <link name="{prefix}{BASE_FRAME}">\n'
        "    <visual>\n"
        f'      <origin xyz="0 0 {BODY_HEIGHT / 2:.9g}"/>\n'
        f'      <geometry><cylinder radius="{robot.BODY_RADIUS:.9g}" '
        f'length="{BODY_HEIGHT:.9g}"/></geometry>\n'
        '      <material name="shell"><color rgba="0.6 0.8 0.6 0.8"/></material>\n'
        "    </visual>\n"
        f"{wheels}"
        "  </link>\n"
    )
    joints = "".join(_joint(tf, prefix) for tf in robot_transforms(frames))
    return (
        '<?xml version="1.0"?>\n'
        f"<robot name={quoteattr(prefix + ROBOT_NAME)}>\n{body}{joints}</robot>\n"
    )
