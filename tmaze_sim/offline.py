"""The task's rules run offline over a recorded path: what the simulator would have said.

A bag from a real robot, or one whose task events were not recorded, still has the robot's
path; `replay_task` feeds it, step by step, to the same `TaskState` the simulator runs, and
so recovers the laps, reward visits, routes, door states and the episode's outcome. On a
simulator's own path (ground-truth odometry) the replay is the simulator's task bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .events import TaskEvent
from .maze import DEFAULT_MAZE, Maze
from .outcome import TrialOutcome, task_outcomes
from .task import DoorLogic, TaskState
from .task_config import TIMEOUT_STEPS, TaskConfig


@dataclass
class TaskReplay:
    """The task events (episode_start and episode_end included), the doors' closed state after
    each step (steps + 1, doors), and the outcome (its seed None where the seed is unknown)."""

    events: list[TaskEvent]
    door_closed: np.ndarray
    outcome: TrialOutcome


def replay_task(
    poses: np.ndarray,
    seed: int | None = 0,
    max_steps: int = TIMEOUT_STEPS,
    maze: Maze = DEFAULT_MAZE,
) -> TaskReplay:
    """Run the task over poses (T, 3) (x, y, yaw; row 0 the start, row k after control step
    k) as BatchSimulator does: reset at row 0, one update per later row until the task ends.
    The seed only labels the events (the rules do not use it); None: unknown, left out."""
    task = TaskState(1, DoorLogic(maze), max_steps, TaskConfig())
    row = np.array([0])
    task.reset(row)
    events: list[TaskEvent] = [{"event": "episode_start", "step": 0}]
    closed = [task.door_closed[0].copy()]
    xy = np.asarray(poses, np.float64)[:, :2]
    for k in range(1, len(xy)):
        if task.done[0]:
            break
        events += [event for _, event in task.update(row, xy[k : k + 1])]
        closed.append(task.door_closed[0].copy())
    (outcome,) = task_outcomes(task, [seed])
    if seed is not None:
        events[0]["seed"] = int(seed)
    events.append(outcome.end_event())
    return TaskReplay(events, np.array(closed), outcome)
