"""The e-puck (docs/design.md §4): dimensions and wheel limits, sensor placement, the IR response
table with Webots' noise column, the camera, and the epuck_ros2 driver's cmd_vel arithmetic.

Plain data and small pure functions; `mjcf.py` turns them into MuJoCo bodies, `sensing.py` into
rays and sensor models.
"""

from __future__ import annotations

import numpy as np

BODY_RADIUS = 0.037
BODY_MASS = 0.15
WHEEL_RADIUS = 0.02
AXLE_LENGTH = 0.052
WHEEL_SPEED_MIN, WHEEL_SPEED_MAX = -3.14, 6.28  # rad/s, the paper's range

# How the epuck_ros2 driver turns a cmd_vel into motor commands (its driver.cpp defaults): its
# own wheel distance and radius, then whole motor steps of 0.0068 rad/s, at most 1108 of them.
# The simulator's cmd_vel goes through the same arithmetic, so a controller cannot tell the two
# apart; the controller converts with the same constants.
DRIVER_WHEEL_DISTANCE = 0.05685
DRIVER_WHEEL_RADIUS = 0.02
DRIVER_MOTOR_STEP = 0.0068  # rad/s per motor speed unit
DRIVER_MAX_MOTOR_STEPS = 1108

# Where the epuck_ros2 driver's /tf_static puts the sensors (its driver.cpp): every IR and light
# sensor on one circle of 0.035 m at z = 0, at multiples of 15 deg, the three ground sensors and
# the time-of-flight sensor at the front; a schematic, not the body's geometry (docs/design.md
# §4.2), but the frames its messages name. Its camera node names its images pipuck_image_raw
# and sends no transform for that frame.
DRIVER_SENSOR_RADIUS = 0.035
DRIVER_IR_YAW_DEG = (-15.0, -45.0, -90.0, -150.0, 150.0, 90.0, 45.0, 15.0)
DRIVER_GROUND_SENSORS = 3
DRIVER_CAMERA_FRAME = "pipuck_image_raw"

CONTROL_PERIOD = 0.064  # s (the physics substeps: mjcf.PHYSICS)
GRAVITY = 9.81
N_ACCEL = 3  # accelerometer axes x, y, z

IR_HEIGHT = 0.033
IR_YAW_DEG = np.array([-17.2, -45.9, -90.0, -151.5, 151.2, 90.0, 45.8, 17.1])
N_IR = len(IR_YAW_DEG)  # ps0..ps7
IR_POSITIONS = np.array(
    [
        [0.030, -0.010],
        [0.022, -0.025],
        [0.000, -0.031],
        [-0.030, -0.015],
        [-0.030, 0.015],
        [0.000, 0.031],
        [0.022, 0.025],
        [0.030, 0.010],
    ]
)
# The Webots e-puck distance sensor's lookup table (E-puck.proto's E-puckDistanceSensor):
# distance (m) -> raw value, and the reading's Gaussian noise as a standard deviation relative to
# the raw value (Webots interpolates the noise column linearly in distance like the value).
IR_TABLE_DISTANCE = np.array([0.0, 0.005, 0.01, 0.015, 0.02, 0.03, 0.04, 0.05, 0.06, 0.07])
IR_TABLE_RAW = np.array(
    [4095.0, 2133.33, 1465.73, 601.46, 383.84, 234.93, 158.03, 120.0, 104.09, 67.19]
)
IR_TABLE_NOISE = np.array(
    [0.002, 0.003, 0.007, 0.0406, 0.01472, 0.0241, 0.0287, 0.04225, 0.03065, 0.04897]
)
IR_RAW_MAX = float(IR_TABLE_RAW[0])
IR_MAX_RANGE = float(IR_TABLE_DISTANCE[-1])  # m; the table is flat beyond its last point

CAMERA_POSITION = np.array([0.03, 0.0, 0.028])
CAMERA_HFOV = 0.84  # rad
CAMERA_WIDTH, CAMERA_HEIGHT = 10, 8


def twist_from_wheel_speeds(
    wheel_speeds: np.ndarray, wheel_radius: float = WHEEL_RADIUS, axle: float = AXLE_LENGTH
) -> tuple[np.ndarray, np.ndarray]:
    """Differential drive: (..., 2) wheel speeds (rad/s) -> linear (m/s), angular (rad/s) speed.

    linear = r (wl + wr) / 2, angular = r (wr - wl) / L (counter-clockwise positive).
    """
    w = np.asarray(wheel_speeds, dtype=np.float64)
    left, right = w[..., 0], w[..., 1]
    return wheel_radius * (left + right) / 2.0, wheel_radius * (right - left) / axle


def wheel_speeds_from_twist(
    linear: float, angular: float, wheel_radius: float = WHEEL_RADIUS, axle: float = AXLE_LENGTH
) -> np.ndarray:
    """The inverse: body velocity -> (2,) left, right wheel speeds (rad/s)."""
    half = angular * axle / 2
    return np.array([linear - half, linear + half]) / wheel_radius


def driver_wheel_speeds(linear: float, angular: float) -> np.ndarray:
    """(2,) left, right wheel speeds (rad/s) that the epuck_ros2 driver sets for a cmd_vel:
    the differential drive with its constants, clipped to +-1108 motor steps and truncated to a
    whole step (C++'s double -> int conversion); non-finite input stays non-finite."""
    wheels = wheel_speeds_from_twist(linear, angular, DRIVER_WHEEL_RADIUS, DRIVER_WHEEL_DISTANCE)
    if not np.isfinite(wheels).all():
        return wheels
    steps = np.trunc(
        np.clip(wheels / DRIVER_MOTOR_STEP, -DRIVER_MAX_MOTOR_STEPS, DRIVER_MAX_MOTOR_STEPS)
    )
    return steps * DRIVER_MOTOR_STEP


def ir_ray_directions() -> np.ndarray:
    """(8, 3) unit directions of the IR sensors in the body frame (horizontal)."""
    from . import libm  # numba: not on the import path of the sizes

    yaw = np.deg2rad(IR_YAW_DEG)
    return np.stack([libm.cos(yaw), libm.sin(yaw), np.zeros(N_IR)], axis=1)


def ir_contact_distances() -> np.ndarray:
    """(8,) what each IR sensor reads when a wall square to its axis touches the body: the body
    radius less the sensor's offset along its axis (the sensors sit inside the shell)."""
    from . import libm

    yaw = np.deg2rad(IR_YAW_DEG)
    along = IR_POSITIONS[:, 0] * libm.cos(yaw) + IR_POSITIONS[:, 1] * libm.sin(yaw)
    return BODY_RADIUS - along


def ir_ray_origins() -> np.ndarray:
    """(8, 3) IR sensor positions in the body frame (z above the floor)."""
    return np.column_stack([IR_POSITIONS, np.full(N_IR, IR_HEIGHT)])
