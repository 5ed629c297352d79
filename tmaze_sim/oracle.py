"""An oracle policy that drives a requested order of reward arms from the ground-truth pose.

For tests and as a baseline: it follows the corridor centre lines of each lap (waypoints
derived from the maze description) with a simple pursuit law.
"""

from __future__ import annotations

import math

import numpy as np

from . import robot
from .batch import Readings
from .errors import UserError
from .maze import DEFAULT_MAZE, Maze

WAYPOINT_TOLERANCE = 0.02  # m
MAX_FORWARD = 0.11  # m/s, a little under the e-puck's 0.1256
TURN_GAIN = 4.0  # rad/s per rad of heading error


def lap_waypoints(maze: Maze, arm: int) -> list[tuple[float, float]]:
    """Centre-line corners of the lap to reward arm 1..4, from home back to home."""
    s = maze.spec
    t1 = maze.junction("T1").center
    t2 = maze.junction("T2L" if arm <= 2 else "T2R").center
    t3 = maze.junction(f"T3_{arm}").center
    ret = maze.corridor("seg8-1" if arm <= 2 else "seg8-2").start[0]
    return [t1, (t2[0], t1[1]), t2, (t3[0], t2[1]), t3, (ret, t3[1]), (ret, s.home[1]), s.home]


def max_laps(max_steps: int, maze: Maze = DEFAULT_MAZE) -> int:
    """At most how many laps the oracle can drive in max_steps: the shortest lap's centre line
    at full forward speed, so a list of this many arms never runs out before the timeout."""
    shortest = min(
        np.linalg.norm(np.diff([maze.spec.home, *lap_waypoints(maze, a)], axis=0), axis=1).sum()
        for a in (1, 2, 3, 4)
    )
    return int(np.ceil(max_steps * MAX_FORWARD * robot.CONTROL_PERIOD / shortest))


class OraclePolicy:
    """Wheel speeds (N, 2) for N robots, each following its own order of arms."""

    def __init__(self, orders: list[list[int]], maze: Maze = DEFAULT_MAZE) -> None:
        for order in orders:
            if not order or any(a not in (1, 2, 3, 4) for a in order):
                raise UserError(f"a route is a list of reward arms 1..4, got {order}")
        self.paths = [np.array([p for a in o for p in lap_waypoints(maze, a)]) for o in orders]
        self.index = np.zeros(len(orders), np.int64)

    def reset(self, ids: np.ndarray) -> None:
        self.index[ids] = 0

    def __call__(self, readings: Readings, ids: np.ndarray) -> np.ndarray:
        """Wheel speeds (len(ids), 2) for robots `ids` from their ground-truth poses."""
        out = np.zeros((len(ids), 2))
        for row, i in enumerate(ids):
            x, y, yaw = readings.pose[i]
            path = self.paths[i]
            while (
                self.index[i] < len(path)
                and np.hypot(*(path[self.index[i]] - (x, y))) < WAYPOINT_TOLERANCE
            ):
                self.index[i] += 1
            if self.index[i] >= len(path):
                continue
            tx, ty = path[self.index[i]]
            turn = math.atan2(ty - y, tx - x) - yaw
            err = math.atan2(math.sin(turn), math.cos(turn))  # wrapped to (-pi, pi]
            v = MAX_FORWARD * max(0.0, math.cos(err)) ** 4
            out[row] = robot.wheel_speeds_from_twist(v, TURN_GAIN * err)
        return np.clip(out, robot.WHEEL_SPEED_MIN, robot.WHEEL_SPEED_MAX)
