"""The numpy statements of the simulator's compiled kernels that have no numpy form elsewhere.

Each compiled kernel has one plain statement of what it computes, which the equivalence tests
(test/test_performance.py) hold it to, bit for bit: the sensor models are `sensing.py`'s
functions, the camera `sensing.CameraModel.image`, the rays MuJoCo's `mj_ray`; the task's
per-step tests, the doors' rule and the noise hash are stated here. Nothing on the trial path
calls this module: it is the specification the kernels are tested against.
"""

from __future__ import annotations

import numpy as np

from .task import DOOR_CLEARANCE, HOME_RADIUS, REWARD_RADIUS, DoorLogic, Phase, TaskState


def task_flags(
    logic: DoorLogic, xy: np.ndarray, phase: np.ndarray, visited_lap: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """kernels.task_flags for robots at xy (n, 2) in `phase` (n,) with the lap's visits
    (n, 4): flags (n, 3) = (lap start, top reached, home reached), passed (n, doors behind),
    entering (n, 4) and the nearest top junction (n,), each test seeing the phase the earlier
    ones left (a lap start makes the trial outbound, reaching the top makes it return)."""
    x, y = xy[:, 0], xy[:, 1]
    lap = (phase == Phase.HOME) & (np.abs(x - logic.stem_x) < logic.half_width)
    lap &= y > logic.home[1] + logic.pass_distance
    p = np.where(lap, Phase.OUTBOUND, phase)
    rel = xy[:, None, :] - logic.behind_center[None]
    along = (rel * logic.behind_direction[None]).sum(axis=2)
    across = np.abs(
        rel[..., 0] * logic.behind_direction[:, 1] - rel[..., 1] * logic.behind_direction[:, 0]
    )
    passed = (p != Phase.HOME)[:, None] & (along > logic.pass_distance)
    passed &= across < logic.half_width
    d = np.linalg.norm(xy[:, None, :] - logic.maze.reward_sites[None], axis=2)
    entering = (d < REWARD_RADIUS) & ~(visited_lap & ~lap[:, None])
    top = (p == Phase.OUTBOUND) & (y > logic.top_y - logic.half_width)
    p = np.where(top, Phase.RETURN, p)
    home = (p == Phase.RETURN) & (np.linalg.norm(xy - logic.home[None], axis=1) < HOME_RADIUS)
    arm = np.abs(x[:, None] - logic.t3_x[None]).argmin(axis=1)
    return np.column_stack([lap, top, home]), passed, entering, arm


def move_doors(task: TaskState, ids: np.ndarray, x: np.ndarray, y: np.ndarray) -> None:
    """kernels.move_doors' door rule for trials `ids` at (x, y), in place on `task`: a door
    opens at once and closes once the robot is DOOR_CLEARANCE clear of it; a trial at its
    step limit is done."""
    task.done[ids] |= task.steps[ids] >= task.max_steps
    wanted = task.door_wanted[ids]
    closed = task.door_closed[ids]
    pending = wanted & ~closed
    for d in np.flatnonzero(pending.any(axis=0)):
        clear = ~task.logic.boxes[d].contains_disk(x, y, DOOR_CLEARANCE)
        closed[:, d] |= pending[:, d] & clear
    task.door_closed[ids] = closed & wanted


def splitmix64(x: np.ndarray) -> np.ndarray:
    """The splitmix64 finaliser of uint64 x (kernels._splitmix64), wrapping as C does."""
    with np.errstate(over="ignore"):
        x = x + np.uint64(0x9E3779B97F4A7C15)
        x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return x ^ (x >> np.uint64(31))


def counter_normal(seed: np.ndarray, step: np.ndarray, channel_key: int, n: int) -> np.ndarray:
    """sensing.counter_normal: (len(seed), n) standard normals, a splitmix64 key per (seed,
    step, channel), one hash per pair of normals, Box-Muller on its two 32-bit halves."""
    with np.errstate(over="ignore"):
        key = splitmix64(np.asarray(seed).astype(np.uint64) * np.uint64(0x632BE59BD9B4E019))
        key = splitmix64(key ^ (np.asarray(step).astype(np.uint64) + np.uint64(1)))
        key = splitmix64(key ^ np.uint64(channel_key))
        pairs = (n + 1) // 2
        bits = splitmix64(
            key[:, None] + np.arange(pairs, dtype=np.uint64) * np.uint64(0xD1B54A32D192ED03)
        )
    scale = 1.0 / 4294967296.0
    u1 = ((bits >> np.uint64(32)).astype(np.float64) + 0.5) * scale
    u2 = ((bits & np.uint64(0xFFFFFFFF)).astype(np.float64) + 0.5) * scale
    r, theta = np.sqrt(-2.0 * np.log(u1)), 2.0 * np.pi * u2
    return np.concatenate([r * np.cos(theta), r * np.sin(theta)], axis=1)[:, :n]
