"""The task's rules run offline over a recorded path: what the simulator would have said.

A bag from a real robot, or one whose task events were not recorded, still has the robot's
path; `replay_task` feeds it, step by step, to the same `TaskState` the simulator runs, and
so recovers the laps, reward visits, routes, door states and the episode's outcome. On a
simulator's own path (ground-truth odometry) the replay is the simulator's task bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from .maze import DEFAULT_MAZE, Maze
from .rollout import trial_outcomes
from .task import TIMEOUT_STEPS, DoorLogic, TaskState


@dataclass
class TaskReplay:
    """The task events (episode_start and episode_end included), the doors' closed state after
    each step (steps + 1, doors), and the outcome, as `trial_outcomes` gives it."""

    events: list[dict]
    door_closed: np.ndarray
    outcome: dict


def replay_task(
    poses: np.ndarray,
    seed: int | None = 0,
    max_steps: int = TIMEOUT_STEPS,
    maze: Maze = DEFAULT_MAZE,
) -> TaskReplay:
    """Run the task over poses (T, 3) (x, y, yaw; row 0 the start, row k after control step
    k) as BatchSimulator does: reset at row 0, one update per later row until the task ends.
    The seed only labels the events (the rules do not use it); None: unknown, left out."""
    task = TaskState(1, DoorLogic(maze), max_steps)
    row = np.array([0])
    task.reset(row)
    events = [{"event": "episode_start", "step": 0}]
    closed = [task.door_closed[0].copy()]
    xy = np.asarray(poses, np.float64)[:, :2]
    for k in range(1, len(xy)):
        if task.done[0]:
            break
        events += [event for _, event in task.update(row, xy[k : k + 1])]
        closed.append(task.door_closed[0].copy())
    # trial_outcomes reads a simulator's task, seeds and size; this replay is a simulator of one
    outcome = trial_outcomes(SimpleNamespace(task=task, seeds=np.array([seed or 0]), n=1))[0]
    if seed is None:
        del outcome["seed"]
    else:
        events[0]["seed"] = int(seed)
    events.append({"event": "episode_end", "step": outcome["steps"], **outcome})
    return TaskReplay(events, np.array(closed), outcome)
