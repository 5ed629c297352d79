"""What RViz and Foxglove need to draw a trial, as plain data shaped like the ROS messages.

Frames (REP 105): `odom -> base_link` is the robot's ground-truth pose (the simulator's odometry
is exact, so odom is also the maze's frame); `base_link -> ps0..ps7, camera, imu` place the
sensors where `tmaze_sim.robot` puts them (base_link on the floor under the body's centre, x
forward): each IR sensor at its position and height facing along its ray, the camera at its
position facing forward, and the accelerometer at the body's origin, where the simulator
measures it. The frame ids are the ones the sensor messages carry.

The maze (`maze_markers`): walls, doors (opaque when closed, faint when open), landmark panels
in their grey, home and the reward sites as discs with their numbers, and on request the
analysis bins, all in the odom frame. `tmaze_contract.scene` serialises both.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from . import robot
from .maze import Box, Maze
from .task import HOME_RADIUS, REWARD_RADIUS

ODOM_FRAME = "odom"
BASE_FRAME = "base_link"
CAMERA_FRAME = "camera"
# REP 103: an image's frame has z forward, x right, y down; the camera's frame is the body's way
# (x forward, z up). The images name this one.
CAMERA_OPTICAL_FRAME = "camera_optical"
IMU_FRAME = "imu"
RANGE_FRAMES: tuple[str, ...] = tuple(f"ps{i}" for i in range(len(robot.IR_YAW_DEG)))

Vector = tuple[float, float, float]
Quaternion = tuple[float, float, float, float]  # x, y, z, w
OPTICAL_ROTATION: Quaternion = (-0.5, 0.5, -0.5, 0.5)  # camera -> camera_optical: rpy -90, 0, -90

# visualization_msgs/Marker types used here
CUBE, CYLINDER, TEXT_VIEW_FACING = 1, 3, 9
DISC_HEIGHT = 0.002  # m: home and reward discs lie flat on the floor
OPEN_DOOR_ALPHA = 0.15
BIN_ALPHA = 0.25
BIN_FILL = 0.9  # of a bin's size: a gap shows where one bin ends


@dataclass(frozen=True)
class Transform:
    """One geometry_msgs/TransformStamped without its stamp."""

    parent: str
    child: str
    translation: Vector
    rotation: Quaternion


def yaw_quaternion(yaw: float) -> Quaternion:
    """The rotation about z by `yaw` radians."""
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


def odom_transform(x: float, y: float, yaw: float) -> Transform:
    """odom -> base_link for a pose on the floor."""
    return Transform(ODOM_FRAME, BASE_FRAME, (float(x), float(y), 0.0), yaw_quaternion(yaw))


def _vector(v: Sequence[float] | np.ndarray) -> Vector:
    """Three numbers as a Vector of floats."""
    x, y, z = (float(c) for c in v)
    return (x, y, z)


def sensor_transforms() -> tuple[Transform, ...]:
    """base_link -> ps0..ps7, camera (-> camera_optical), imu: the sensors' poses on the
    robot."""
    origins = robot.ir_ray_origins()
    yaws = np.deg2rad(robot.IR_YAW_DEG)
    ir = tuple(
        Transform(BASE_FRAME, frame, _vector(origin), yaw_quaternion(yaw))
        for frame, origin, yaw in zip(RANGE_FRAMES, origins, yaws, strict=True)
    )
    camera = Transform(
        BASE_FRAME,
        CAMERA_FRAME,
        _vector(robot.CAMERA_POSITION),
        yaw_quaternion(0.0),
    )
    optical = Transform(CAMERA_FRAME, CAMERA_OPTICAL_FRAME, (0.0, 0.0, 0.0), OPTICAL_ROTATION)
    imu = Transform(BASE_FRAME, IMU_FRAME, (0.0, 0.0, 0.0), yaw_quaternion(0.0))
    return (*ir, camera, optical, imu)


def driver_transforms() -> tuple[Transform, ...]:
    """The real e-puck's frames as the epuck_ros2 driver's /tf_static has them (tmaze_sim.robot:
    base_link -> ps0..ps7, ls0..ls7, gs0..gs2, tof, laser_scanner), and base_link -> the camera
    node's image frame, which it names but sends no transform for: at the camera, REP 103's
    optical orientation."""
    r = robot.DRIVER_SENSOR_RADIUS
    out = []
    for kind in ("ps", "ls"):
        for i, deg in enumerate(robot.DRIVER_IR_YAW_DEG):
            a = math.radians(deg)
            out.append(
                Transform(
                    BASE_FRAME,
                    f"{kind}{i}",
                    (r * math.cos(a), r * math.sin(a), 0.0),
                    yaw_quaternion(a),
                )
            )
    for i in range(robot.DRIVER_GROUND_SENSORS):
        a = math.radians(robot.DRIVER_IR_YAW_DEG[i])  # the driver turns them like ps0..ps2
        out.append(
            Transform(BASE_FRAME, f"gs{i}", (r - 0.005, 0.009 - i * 0.009, 0.0), yaw_quaternion(a))
        )
    out.append(Transform(BASE_FRAME, "tof", (r, 0.0, 0.0), yaw_quaternion(0.0)))
    out.append(Transform(BASE_FRAME, "laser_scanner", (0.0, 0.0, 0.0), yaw_quaternion(0.0)))
    out.append(
        Transform(
            BASE_FRAME,
            robot.DRIVER_CAMERA_FRAME,
            _vector(robot.CAMERA_POSITION),
            OPTICAL_ROTATION,
        )
    )
    return tuple(out)


ROBOTS = ("sim", "epuck_ros2")
"""Whose frames: the simulator's sensor poses, or the epuck_ros2 driver's."""


def robot_transforms(robot: str = "sim") -> tuple[Transform, ...]:
    """base_link -> every sensor frame of ``robot`` (one of ROBOTS); ValueError otherwise."""
    if robot == "sim":
        return sensor_transforms()
    if robot == "epuck_ros2":
        return driver_transforms()
    raise ValueError(f"robot must be one of {', '.join(ROBOTS)}, got {robot!r}")


@dataclass(frozen=True)
class MarkerSpec:
    """The fields of one visualization_msgs/Marker that the maze uses (frame: odom)."""

    ns: str
    id: int
    type: int
    position: Vector
    scale: Vector
    color: tuple[float, float, float, float]  # r, g, b, a in 0..1
    text: str = ""


def _grey(value: int, alpha: float = 1.0) -> tuple[float, float, float, float]:
    g = value / 255.0
    return (g, g, g, alpha)


def _box(ns: str, index: int, box: Box, color: tuple[float, float, float, float]) -> MarkerSpec:
    return MarkerSpec(ns, index, CUBE, box.center, _vector([2.0 * h for h in box.half]), color)


def maze_markers(
    maze: Maze, door_closed: np.ndarray | None = None, bins: bool = False
) -> list[MarkerSpec]:
    """The maze as markers; `door_closed` (doors,) bool, default every door open."""
    s = maze.spec
    closed = np.zeros(len(maze.doors), bool) if door_closed is None else door_closed
    markers = [_box("walls", i, w, _grey(s.wall_grey)) for i, w in enumerate(maze.walls)]
    markers += [
        _box("doors", i, d, _grey(s.door_grey, 1.0 if shut else OPEN_DOOR_ALPHA))
        for i, (d, shut) in enumerate(zip(maze.doors, closed, strict=True))
    ]
    markers += [
        _box("landmarks", i, p, _grey(mark.grey))
        for i, (p, mark) in enumerate(zip(maze.panels, s.landmarks, strict=True))
    ]
    disc = (2 * HOME_RADIUS, 2 * HOME_RADIUS, DISC_HEIGHT)
    markers.append(MarkerSpec("home", 0, CYLINDER, (*s.home, 0.0), disc, (0.2, 0.4, 1.0, 0.8)))
    for arm, site in enumerate(s.rewards, start=1):
        markers.append(
            MarkerSpec(
                "rewards",
                arm,
                CYLINDER,
                (*site, 0.0),
                (2 * REWARD_RADIUS, 2 * REWARD_RADIUS, DISC_HEIGHT),
                (1.0, 0.8, 0.1, 0.8),
            )
        )
        markers.append(
            MarkerSpec(
                "reward_labels",
                arm,
                TEXT_VIEW_FACING,
                (*site, s.wall_height),
                (0.0, 0.0, 0.05),
                (1.0, 1.0, 1.0, 1.0),
                str(arm),
            )
        )
    if bins:
        size = (BIN_FILL * s.bin_size[0], BIN_FILL * s.bin_size[1], DISC_HEIGHT)
        markers += [
            MarkerSpec("bins", i, CUBE, (float(x), float(y), 0.0), size, (0.3, 0.9, 0.3, BIN_ALPHA))
            for i, (x, y) in enumerate(maze.bin_centers)
        ]
    return markers
