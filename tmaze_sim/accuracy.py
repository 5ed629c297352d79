"""How faithful a choice of physics settings is: oracle laps against a fine reference, and a
robot driven into a wall.

The settings in use (mjcf.PHYSICS) are the cheapest whose oracle laps stay within
MAX_LAP_ERROR_M and MAX_LAP_ERROR_RAD of the 1 ms reference on every route and whose wall
contacts stay physical; test_performance.py checks both, and that one substep fewer fails.
"""

from __future__ import annotations

import numpy as np

from . import robot
from .batch import BatchSimulator
from .maze import DEFAULT_MAZE
from .mjcf import REFERENCE_PHYSICS, PhysicsSettings
from .oracle import OraclePolicy

ROUTES = (1, 2, 3, 4)  # a lap to each reward arm
MAX_LAP_ERROR_M = 0.002
MAX_LAP_ERROR_RAD = np.deg2rad(1.0)
MAX_PENETRATION_M = 0.005  # half a door's thickness
MAX_SPEED_AFTER_STOP = 0.05  # of the approach speed: a wall gives no energy back


def oracle_lap(physics: PhysicsSettings, arm: int, seed: int = 0) -> np.ndarray:
    """(steps + 1, 3) poses of the oracle's lap from home to reward arm `arm` and home again."""
    sim = BatchSimulator(1, max_steps=3000, nthread=1, physics=physics)
    oracle, row = OraclePolicy([[arm]]), np.array([0])
    readings = sim.reset(np.array([seed]))
    oracle.reset(row)
    poses = [readings.pose[0].copy()]
    while oracle.index[0] < len(oracle.paths[0]) and not sim.done[0]:
        readings, _ = sim.step(oracle(readings, row))
        poses.append(readings.pose[0].copy())
    if sim.task.routes_completed[0] != 1:
        raise RuntimeError(f"the oracle's lap to arm {arm} did not complete its route")
    return np.array(poses)


def lap_error(poses: np.ndarray, reference: np.ndarray) -> tuple[float, float]:
    """Largest position (m) and heading (rad) difference of two laps, step by step; the shorter
    lap waits at its last pose (home) for the longer one."""
    n = max(len(poses), len(reference))
    a, b = (np.concatenate([p, np.repeat(p[-1:], n - len(p), axis=0)]) for p in (poses, reference))
    heading = np.abs(np.angle(np.exp(1j * (a[:, 2] - b[:, 2]))))
    return float(np.hypot(*(a[:, :2] - b[:, :2]).T).max()), float(heading.max())


def route_errors(
    physics: PhysicsSettings, reference: PhysicsSettings = REFERENCE_PHYSICS
) -> tuple[float, float]:
    """The largest lap_error over ROUTES of `physics` against `reference`."""
    errors = [lap_error(oracle_lap(physics, a), oracle_lap(reference, a)) for a in ROUTES]
    return max(e[0] for e in errors), max(e[1] for e in errors)


def wall_contact(physics: PhysicsSettings, yaw: float = np.pi) -> dict[str, float]:
    """Drive at full speed into the closed home door H_W (heading `yaw`) for 100 steps, then
    stop for 50: the deepest penetration of the chassis into the door (m), and the fastest
    speed after the stop relative to the approach speed."""
    door = DEFAULT_MAZE.door("H_W")
    face = door.center[0] + door.half[0]
    sim = BatchSimulator(1, nthread=1, physics=physics)
    sim.reset(np.array([0]))
    sim._qpos[0] = (face + robot.BODY_RADIUS + 0.05, DEFAULT_MAZE.spec.home[1], yaw)
    x, speed = [], []
    for k in range(150):
        wheels = np.full((1, 2), robot.WHEEL_SPEED_MAX if k < 100 else 0.0)
        readings, _ = sim.step(wheels)
        x.append(readings.pose[0, 0])
        speed.append(float(np.hypot(*sim._qvel[0, :2])))
    penetration = robot.BODY_RADIUS - (np.array(x) - face)
    return {
        "penetration_m": float(penetration.max()),
        "speed_after_stop": max(speed[101:]) / max(speed[:10]),
    }
