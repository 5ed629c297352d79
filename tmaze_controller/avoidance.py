"""The obstacle-avoidance reflex and the final wheel command.

The paper's robot "had a default obstacle avoidance algorithm that used the 8 proximity sensors,
which only influenced movement when the robot was very close to an obstacle, to move away from
the closest point of contact" (after Fajen and Warren, 2003), its signal added to the network's
wheel speeds. Each reading is turned into a clearance: the distance the table gives it, less
what that sensor reads when a wall square to it touches the body (the sensors sit a few
millimetres inside the shell). The closest point of contact is the sensor of least clearance.
The reflex is silent while that clearance exceeds AVOID_ONSET_CLEARANCE, a third of the 18 mm a
robot on a corridor's centre line has on either side, and grows linearly to full strength s = 1
at contact. At strength s from a contact at heading theta it adds
    drive = -K_drive s cos(theta)        (back off from a contact ahead, pull away from one behind)
    turn  = -K_turn s sign(theta)        (turn the heading away from the contact's side)
as wheel speeds. K_drive lets the reflex overcome a full-speed network command into a wall
before the shell touches it, so a robot never pins itself (a robot pressed into a wall by its
drive cannot turn against the contact's friction). Only the single closest contact acts, so a
wall met head-on or a corner never balances a left push against a right one: the nearer of the
two front sensors (17 degrees off the axis, never on it) picks the side to turn to.
"""

import numpy as np

from tmaze_controller import kernels
from tmaze_controller.sensors import raw_to_distance
from tmaze_sim import libm
from tmaze_sim.robot import (
    IR_RAW_MAX,
    IR_TABLE_DISTANCE,
    IR_TABLE_RAW,
    IR_YAW_DEG,
    N_IR,
    WHEEL_SPEED_MAX,
    WHEEL_SPEED_MIN,
    ir_contact_distances,
)
from tmaze_sim.task_config import TaskConfig

SENSOR_YAW = np.deg2rad(IR_YAW_DEG)  # counter-clockwise from forward, ps0..ps7
CONTACT_DISTANCE = ir_contact_distances()  # (8,) m, each sensor's reading at contact

AVOID_ONSET_CLEARANCE = 0.006  # m: silent while every sensor has more clearance than this
# A wall met head-on touches the shell at 0.68 strength (ps0/ps7 look 17 degrees off it):
# 12 x 0.68 x cos 17 = 7.8 rad/s outweighs the network's 6.28 before contact.
AVOID_DRIVE_GAIN = 12.0  # rad/s at full strength
AVOID_TURN_GAIN = 6.0  # rad/s per wheel, opposite signs, at full strength


def contact_clearance(proximity_input: np.ndarray) -> np.ndarray:
    """(N, 8) proximity inputs (raw / 4095) -> (N, 8) clearance in metres: reading less the
    sensor's contact reading (<= 0 at contact)."""
    return raw_to_distance(proximity_input * IR_RAW_MAX) - CONTACT_DISTANCE


def contact_strength(clearance: np.ndarray) -> np.ndarray:
    """Strength of a contact at a clearance: 0 beyond AVOID_ONSET_CLEARANCE, 1 at contact,
    linear between."""
    return np.clip(1.0 - clearance / AVOID_ONSET_CLEARANCE, 0.0, 1.0)


def avoidance_wheel_speeds(
    proximity_input: np.ndarray, tables: kernels.ReflexTables | None = None
) -> np.ndarray:
    """(N, 8) proximity inputs (raw / 4095) -> (N, 2) left, right wheel speeds (rad/s) to add:
    away from the closest point of contact, zero unless it is within AVOID_ONSET_CLEARANCE.

    Turning left (counter-clockwise) means the right wheel faster. NaN inputs read as far.
    """
    p = np.asarray(proximity_input, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != N_IR:
        raise ValueError(f"proximity input must have shape (N, 8), got {p.shape}")
    # kernels.avoidance computes, in one pass, what reflex_reference computes (on a contiguous
    # copy: one compiled version whatever the caller's layout)
    out = np.empty((len(p), 2))
    kernels.avoidance(np.ascontiguousarray(p), REFLEX_TABLES if tables is None else tables, out)
    return out


def reflex_reference(p: np.ndarray) -> np.ndarray:
    """avoidance_wheel_speeds of (N, 8) float64 proximity inputs, from the named functions."""
    clearance = contact_clearance(np.nan_to_num(p, nan=0.0))
    closest = clearance.argmin(axis=1)
    strength = contact_strength(clearance[np.arange(len(p)), closest])
    theta = SENSOR_YAW[closest]
    drive = -AVOID_DRIVE_GAIN * strength * libm.cos(theta)
    turn = -AVOID_TURN_GAIN * strength * np.sign(theta)
    return differential_wheel_speeds(drive, turn)


def reflex_tables(
    onset: float = AVOID_ONSET_CLEARANCE,
    drive_gain: float = AVOID_DRIVE_GAIN,
    turn_gain: float = AVOID_TURN_GAIN,
) -> kernels.ReflexTables:
    """What kernels.avoidance reads: the IR tables, the sensors' contact readings and headings,
    and the reflex's onset clearance and gains (a task's knobs, tmaze_sim.task_config)."""
    return kernels.ReflexTables(
        np.ascontiguousarray(IR_TABLE_RAW[::-1]),
        np.ascontiguousarray(IR_TABLE_DISTANCE[::-1]),
        IR_RAW_MAX,
        CONTACT_DISTANCE,
        libm.cos(SENSOR_YAW),
        np.sign(SENSOR_YAW),
        float(onset),
        float(drive_gain),
        float(turn_gain),
    )


def task_reflex_tables(task: TaskConfig) -> kernels.ReflexTables:
    """`reflex_tables` of a task's reflex knobs."""
    return reflex_tables(task.reflex_onset_clearance, task.reflex_drive_gain, task.reflex_turn_gain)


REFLEX_TABLES = reflex_tables()


def differential_wheel_speeds(drive: np.ndarray, turn: np.ndarray) -> np.ndarray:
    """(N, 2) left, right wheel speeds: common `drive` and `turn` (> 0 counter-clockwise)."""
    return np.stack((drive - turn, drive + turn), axis=1)


def clip_wheel_speeds(wheel_speeds: np.ndarray) -> np.ndarray:
    """Wheel speeds limited to the e-puck's range, [-3.14, 6.28] rad/s."""
    return np.clip(wheel_speeds, WHEEL_SPEED_MIN, WHEEL_SPEED_MAX)


def finite_or_zero(network_y: np.ndarray) -> np.ndarray:
    """The network's outputs with any non-finite value (impossible with finite weights, but a
    command must never be NaN) read as 0."""
    y = np.asarray(network_y, dtype=np.float64)
    return np.where(np.isfinite(y), y, 0.0)


def motor_command(network_y: np.ndarray, avoidance: np.ndarray) -> np.ndarray:
    """Wheel speeds (N, 2): network output + avoidance, clipped to [-3.14, 6.28] rad/s."""
    return clip_wheel_speeds(finite_or_zero(network_y) + avoidance)


def wheel_command(network_y: np.ndarray, avoidance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(motor_command, reflex_changed_command) of (N, 2) network outputs and reflex terms, in one
    compiled pass (the same numbers)."""
    y = np.asarray(network_y, dtype=np.float64)
    wheels, changed = np.empty((len(y), 2)), np.empty(len(y), bool)
    kernels.wheel_command(y, avoidance, WHEEL_SPEED_MIN, WHEEL_SPEED_MAX, wheels, changed)
    return wheels, changed


def reflex_changed_command(network_y: np.ndarray, avoidance: np.ndarray) -> np.ndarray:
    """(N,) whether the reflex changed the wheel command: the command with it differs from the
    network's own (clipped) command."""
    alone = clip_wheel_speeds(finite_or_zero(network_y))
    return (motor_command(network_y, avoidance) != alone).any(axis=1)
