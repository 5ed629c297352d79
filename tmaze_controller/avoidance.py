"""Reflexive obstacle avoidance and the final wheel command (SPEC 5).

After Fajen and Warren (2003): an obstacle at heading angle theta and distance d repels the
heading with a strength that falls off exponentially with both. Each IR sensor i reading a
distance d_i contributes
    turn_i = -K_turn sign(theta_i) exp(-c_angle |theta_i|) s(d_i),
with s(d) = (exp(-c_dist d) - exp(-c_dist D)) / (1 - exp(-c_dist D)) the distance fall-off
shifted so that it is 1 at contact and exactly 0 at and beyond D = AVOID_DISTANCE: the reflex
only acts very close to a wall and is continuous where it switches on. Contacts ahead, of total
strength f = sum_i max(cos theta_i, 0) s(d_i), back the robot off (drive = -K_back f) and turn
it toward the clearer front side (K_front f): a pure repulsion balances exactly for a wall met
head-on or a corner, and a robot held there by its network would stay pinned.
Both are wheel-speed terms (rad/s) added to the network's outputs before clipping.
"""

import numpy as np

from tmaze_controller.sensors import IR_RAW_MAX, N_PROXIMITY, raw_to_distance
from tmaze_sim.robot import IR_YAW_DEG, WHEEL_SPEED_MAX, WHEEL_SPEED_MIN

SENSOR_YAW = np.deg2rad(IR_YAW_DEG)  # SPEC 3, counter-clockwise from forward, ps0..ps7

AVOID_DISTANCE = 0.02  # m; the reflex is silent at and beyond this sensor reading
AVOID_TURN_GAIN = 6.0  # rad/s wheel-speed difference (each wheel, opposite signs) at contact
AVOID_FRONT_TURN_GAIN = 6.0  # rad/s toward the clearer side per unit of frontal contact
AVOID_BACK_GAIN = 6.0  # rad/s wheel speed pushing away from a head-on contact: enough to
# cancel a full-speed network command, so the robot never pins itself against a wall
AVOID_ANGLE_DECAY = 1.0  # 1/rad: a contact ahead turns the robot harder than one at its side
RIGHT_FRONT, LEFT_FRONT = [0, 1, 2], [5, 6, 7]
AVOID_DISTANCE_DECAY = 100.0  # 1/m: repulsion grows steeply over the last centimetre


def distance_falloff(distance: np.ndarray) -> np.ndarray:
    """s(d): 1 at contact, exponential decay, exactly 0 at and beyond AVOID_DISTANCE."""
    edge = np.exp(-AVOID_DISTANCE_DECAY * AVOID_DISTANCE)
    s = (np.exp(-AVOID_DISTANCE_DECAY * distance) - edge) / (1.0 - edge)
    return np.clip(s, 0.0, 1.0)


def angle_falloff(yaw: np.ndarray) -> np.ndarray:
    """sign(theta) exp(-c |theta|): which way, and how hard, a contact at yaw theta turns away."""
    return np.sign(yaw) * np.exp(-AVOID_ANGLE_DECAY * np.abs(yaw))


def avoidance_wheel_speeds(proximity_input: np.ndarray) -> np.ndarray:
    """(N, 8) proximity inputs (raw / 4095) -> (N, 2) left, right wheel speeds (rad/s) to add.

    Zero unless some reading is nearer than AVOID_DISTANCE. Each close contact turns the robot
    away from its side (Fajen-Warren repulsion, strongest ahead); contacts ahead also back it
    off, and turn it toward the clearer front side, so that a head-on wall or a corner does not
    leave it balanced between left and right. Turning left (counter-clockwise) means the right
    wheel faster.
    """
    p = np.asarray(proximity_input, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != N_PROXIMITY:
        raise ValueError(f"proximity input must have shape (N, 8), got {p.shape}")
    p = np.nan_to_num(p, nan=0.0)
    strength = distance_falloff(raw_to_distance(p * IR_RAW_MAX))  # (N, 8)
    lateral_turn = -AVOID_TURN_GAIN * (strength * angle_falloff(SENSOR_YAW)).sum(axis=1)
    frontal = (strength * np.maximum(np.cos(SENSOR_YAW), 0.0)).sum(axis=1)
    turn = lateral_turn + AVOID_FRONT_TURN_GAIN * frontal * clearer_side(p)
    return differential_wheel_speeds(-AVOID_BACK_GAIN * frontal, turn)


def clearer_side(proximity_input: np.ndarray) -> np.ndarray:
    """+1 (turn left) where the right front sensors (ps0..ps2) read at least as close as the
    left ones (ps5..ps7), else -1; over the sensors' whole range, not only the reflex's."""
    right = proximity_input[:, RIGHT_FRONT].sum(axis=1)
    left = proximity_input[:, LEFT_FRONT].sum(axis=1)
    return np.where(right >= left, 1.0, -1.0)


def differential_wheel_speeds(drive: np.ndarray, turn: np.ndarray) -> np.ndarray:
    """(N, 2) left, right wheel speeds: common `drive` and `turn` (> 0 counter-clockwise)."""
    return np.stack((drive - turn, drive + turn), axis=1)


def motor_command(network_y: np.ndarray, avoidance: np.ndarray) -> np.ndarray:
    """Wheel speeds (N, 2): network output + avoidance, clipped to [-3.14, 6.28] rad/s.

    A non-finite network output (impossible with finite weights, but a command must never be
    NaN) counts as 0 before the avoidance term is added.
    """
    y = np.asarray(network_y, dtype=np.float64)
    y = np.where(np.isfinite(y), y, 0.0)
    return np.clip(y + avoidance, WHEEL_SPEED_MIN, WHEEL_SPEED_MAX)
