"""The task's rules (docs/design.md §5) for N trials at once: doors, reward visits, routes, fitness.

A lap runs H -> stem -> T1 -> T2 -> reward vertical k -> T3_k -> nearer return -> H. Doors
make it one-way: past a junction, or a turn of the return path, the branch's door closes behind
the robot; past T3_k every
reward vertical's top door and the top corridor's far side close, and the home door on the
return side opens; back at H both home doors close; leaving H northward starts the next lap
with every outbound door open again. A door asked to close waits until the robot is clear of
it, so no door ever closes onto the robot.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from . import robot
from .events import RowEvents
from .kernels import (
    ENTERING_REWARD,
    HOME_REACHED,
    LAP_STARTED,
    PASSED_TURN,
    TOP_REACHED,
    TaskRules,
    move_doors,
    task_flags,
)
from .maze import DIRECTIONS, Maze
from .task_config import TaskConfig

REWARD_RADIUS = 0.06  # m: a visit is the robot's centre within this of a reward site
HOME_RADIUS = 0.06  # m: reaching home, likewise
N_ARMS = 4


# a door closes behind the robot only once its body is this far clear of the door's box
DOOR_CLEARANCE = robot.BODY_RADIUS + 0.002  # m


class Phase(IntEnum):
    HOME = 0
    OUTBOUND = 1
    RETURN = 2


def trial_fitness(
    rewards: np.ndarray,
    routes_completed: np.ndarray,
    reward_visits: np.ndarray,
    repeats: np.ndarray,
    repeat_penalty: float,
) -> np.ndarray:
    """Paper eq. 3: distinct rewards + completed routes / reward visits (0 without a visit)
    - repeat_penalty x repeats (the paper's 0.2, TaskConfig.repeat_penalty)."""
    visits = np.asarray(reward_visits, float)
    portion = np.divide(routes_completed, visits, out=np.zeros_like(visits), where=visits > 0)
    return np.asarray(rewards, float) + portion - repeat_penalty * np.asarray(repeats, float)


def time_bonus(steps: np.ndarray, max_steps: int, weight: float) -> np.ndarray:
    """The optional time term (TaskConfig.fitness_time_weight): weight x (1 - steps / max_steps),
    more for a trial that ends sooner, 0 for one that runs to the timeout."""
    return weight * (1.0 - np.asarray(steps, float) / max_steps)


def task_fitness(
    rewards: np.ndarray,
    routes_completed: np.ndarray,
    reward_visits: np.ndarray,
    repeats: np.ndarray,
    steps: np.ndarray,
    max_steps: int,
    task: TaskConfig,
) -> np.ndarray:
    """A trial's fitness in `task`: eq. 3 with its repeat penalty, plus its time term where its
    weight is not 0 (so that the default task's fitness is eq. 3's own number)."""
    eq3 = trial_fitness(rewards, routes_completed, reward_visits, repeats, task.repeat_penalty)
    if task.fitness_time_weight == 0:
        return eq3
    return eq3 + time_bonus(steps, max_steps, task.fitness_time_weight)


def paper_doors(maze: Maze) -> tuple[str, ...]:
    """The doors the paper names (docs/design.md §14, D6): one closing behind the robot at each
    T-intersection below the top corridor, and, past the third, the far side of the top corridor."""
    out = []
    for j in maze.spec.junctions:
        branches = (
            [b for b in j.door_branches if b != "S"]
            if j.name.startswith("T3_")
            else j.door_branches
        )
        out += [f"{j.name}_{b}" for b in branches]
    return tuple(out)


@dataclass
class DoorLogic:
    """Which doors each rule touches, derived once from the maze; with door_set "paper", the
    doors outside `paper_doors` never close (their geometry stays, open)."""

    maze: Maze
    door_set: str = "full"
    names: tuple[str, ...] = field(init=False)
    pass_distance: float = field(init=False)

    def __post_init__(self) -> None:
        m = self.maze
        self.names = m.door_names
        self.pass_distance = m.door_pass_distance(robot.BODY_RADIUS)
        idx = {n: i for i, n in enumerate(self.names)}
        s = m.spec
        # turns whose branch doors close behind a robot that passed into the branch
        self.behind: list[tuple[int, tuple[float, float], tuple[float, float]]] = []
        top_doors: list[int] = []
        far_door: list[int] = []
        t3_x: list[float] = []
        for j in (*s.junctions, *s.corners):
            if j.name.startswith("T3_"):
                top_doors.append(idx[f"{j.name}_S"])
                far = next(b for b in j.door_branches if b != "S")
                far_door.append(idx[f"{j.name}_{far}"])
                # the robot must go away from the far side; home's door on that side opens
                t3_x.append(j.center[0])
                self.top_y = j.center[1]
                continue
            for b in j.door_branches:
                self.behind.append((idx[f"{j.name}_{b}"], j.center, DIRECTIONS[b]))
        kept = self.names if self.door_set == "full" else paper_doors(m)
        self.never_closed = np.array(
            [i for i, n in enumerate(self.names) if n not in kept], np.int64
        )
        self.behind_door = np.array([d for d, _, _ in self.behind])
        self.behind_center = np.array([c for _, c, _ in self.behind], float)
        self.behind_direction = np.array([u for _, _, u in self.behind], float)
        far_branches = [
            next(b for b in j.door_branches if b != "S") for j in s.junctions if j.name[:3] == "T3_"
        ]
        opposite = {"E": "W", "W": "E"}
        self.home_door_for_arm = np.array([idx[f"H_{opposite[b]}"] for b in far_branches])
        self.home_doors = np.array([idx[f"H_{b}"] for b in s.home_doors])
        self.top_doors = np.array(top_doors)
        self.far_door = np.array(far_door)
        self.t3_x = np.array(t3_x)
        self.stem_x, self.home = s.home[0], np.array(s.home)
        self.half_width = m.half_width
        self.boxes = m.doors
        # the doors' footprints as kernels.move_doors reads them: centre x, y, half sizes x, y
        self.door_boxes = np.array(
            [(b.center[0], b.center[1], b.half[0], b.half[1]) for b in self.boxes], np.float64
        ).reshape(-1, 4)
        # the numbers kernels.task_flags tests against
        self.rules = TaskRules(
            stem_x=float(self.stem_x),
            half_width=float(self.half_width),
            lap_y=float(self.home[1] + self.pass_distance),
            pass_distance=float(self.pass_distance),
            top_y=float(self.top_y - self.half_width),
            reward_radius=REWARD_RADIUS,
            home=self.home,
            home_radius=HOME_RADIUS,
            behind_centers=np.ascontiguousarray(self.behind_center),
            behind_directions=np.ascontiguousarray(self.behind_direction),
            reward_sites=np.ascontiguousarray(m.reward_sites, dtype=np.float64),
            t3_x=np.ascontiguousarray(self.t3_x, dtype=np.float64),
            home_phase=int(Phase.HOME),
            outbound_phase=int(Phase.OUTBOUND),
            return_phase=int(Phase.RETURN),
        )


class TaskState:
    """Task state of N trials; `update` advances it by one control step."""

    def __init__(self, n: int, logic: DoorLogic, max_steps: int, task: TaskConfig) -> None:
        self.logic = logic
        self.max_steps = max_steps
        self.config = task  # the task's free choices the fitness reads
        self.n = n
        d = len(logic.names)
        self.phase = np.zeros(n, np.int64)
        self.lap_arm = np.full(n, -1)
        self.visited = np.zeros((n, N_ARMS), bool)
        self.visited_lap = np.zeros((n, N_ARMS), bool)
        self.rewards = np.zeros(n, np.int64)
        self.reward_visits = np.zeros(n, np.int64)
        self.repeats = np.zeros(n, np.int64)
        self.routes_completed = np.zeros(n, np.int64)
        self.steps = np.zeros(n, np.int64)
        self.done = np.zeros(n, bool)
        self.door_wanted = np.zeros((n, d), bool)
        self.door_closed = np.zeros((n, d), bool)
        self.reward_sequence: list[list[int]] = [[] for _ in range(n)]

    def reset(self, ids: np.ndarray) -> None:
        """Start trials `ids` at home: only the two home doors closed."""
        for a in (self.phase, self.steps, self.rewards, self.reward_visits, self.repeats):
            a[ids] = 0
        self.routes_completed[ids] = 0
        self.lap_arm[ids] = -1
        self.visited[ids] = False
        self.visited_lap[ids] = False
        self.done[ids] = False
        self.door_wanted[ids] = False
        self.door_wanted[np.ix_(ids, self.logic.home_doors)] = True
        if self.logic.never_closed.size:
            self.door_wanted[np.ix_(ids, self.logic.never_closed)] = False
        self.door_closed[ids] = self.door_wanted[ids]
        for i in np.atleast_1d(ids):
            self.reward_sequence[i] = []

    @property
    def fitness(self) -> np.ndarray:
        return task_fitness(
            self.rewards,
            self.routes_completed,
            self.reward_visits,
            self.repeats,
            self.steps,
            self.max_steps,
            self.config,
        )

    def update(self, ids: np.ndarray, xy: np.ndarray) -> RowEvents:
        """Apply one control step's rules to trials `ids` at positions xy (len(ids), 2);
        returns (trial, event) pairs in order."""
        L = self.logic
        events: RowEvents = []
        self.steps[ids] += 1
        # every test below, computed for all rows in one compiled pass (kernels.task_flags)
        n = len(ids)
        flags, arm = np.empty((n, 3), bool), np.empty(n, np.int64)
        passed = np.empty((n, len(L.behind_door)), bool)
        entering = np.empty((n, N_ARMS), bool)
        xy, ids = np.ascontiguousarray(xy, np.float64), np.asarray(ids, np.int64)
        found = task_flags(
            ids, xy, self.phase, self.visited_lap, L.rules, flags, passed, entering, arm
        )

        # leaving home northward starts a lap: every outbound door opens again
        for i in ids[flags[:, 0]] if found & LAP_STARTED else ():
            self.phase[i] = Phase.OUTBOUND
            self.lap_arm[i] = -1
            self.visited_lap[i] = False
            self.door_wanted[i] = False
            self.door_wanted[i, L.home_doors] = True
            events.append((int(i), {"event": "lap_start", "step": int(self.steps[i])}))

        # a door closes behind a robot that got past a turn into the door's branch
        if found & PASSED_TURN:
            wanted = self.door_wanted[ids]
            wanted[:, L.behind_door] |= passed
            self.door_wanted[ids] = wanted

        # reward visits: entering a site's radius, once per lap
        for row, visit in (
            zip(*np.nonzero(entering), strict=True) if found & ENTERING_REWARD else ()
        ):
            i = ids[row]
            repeat = bool(self.visited[i, visit])
            self.visited_lap[i, visit] = True
            self.visited[i, visit] = True
            self.lap_arm[i] = visit
            self.reward_visits[i] += 1
            self.repeats[i] += repeat
            self.rewards[i] += not repeat
            self.reward_sequence[i].append(int(visit) + 1)
            ev = {"event": "reward", "step": int(self.steps[i]), "arm": int(visit) + 1}
            events.append((int(i), {**ev, "repeat": repeat}))

        # into T3_k's square: tops of all reward verticals and the far side close (before the
        # robot can reach the far door), home's door on the return side opens
        for row in np.flatnonzero(flags[:, 1]) if found & TOP_REACHED else ():
            i, k = ids[row], arm[row]
            self.phase[i] = Phase.RETURN
            self.door_wanted[i, L.top_doors] = True
            self.door_wanted[i, L.far_door[k]] = True
            self.door_wanted[i, L.home_door_for_arm[k]] = False

        # home again: a route is complete if the lap had a visit; home's doors close
        for i in ids[flags[:, 2]] if found & HOME_REACHED else ():
            self.phase[i] = Phase.HOME
            self.door_wanted[i, L.home_doors] = True
            if self.lap_arm[i] >= 0:
                self.routes_completed[i] += 1
                events.append((int(i), {"event": "route_completed", "step": int(self.steps[i])}))
            if self.rewards[i] == N_ARMS:
                self.done[i] = True

        if L.never_closed.size:
            self.door_wanted[np.ix_(ids, L.never_closed)] = False
        # done at max_steps; doors open at once and close once the robot is clear of them
        move_doors(
            ids, xy, L.door_boxes, DOOR_CLEARANCE * DOOR_CLEARANCE,
            self.door_wanted, self.door_closed, self.steps, self.max_steps, self.done,
        )  # fmt: skip
        return events
