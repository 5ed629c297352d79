"""The controller as a rollout policy (tmaze_sim.rollout): sensor readings -> wheel speeds, for
the fast evaluator, the demo, `tmaze trial` and the baselines (docs/design.md §2.2, §6)."""

from __future__ import annotations

import numpy as np

from tmaze_controller.ablation import Ablation
from tmaze_controller.avoidance import avoidance_wheel_speeds, task_reflex_tables, wheel_command
from tmaze_controller.controller import DEFAULT_TASK, Controller
from tmaze_controller.genome import N_NEURONS
from tmaze_controller.sensors import network_inputs, proximity_input
from tmaze_sim.batch import Readings
from tmaze_sim.rollout import Policy
from tmaze_sim.task_config import TaskConfig


class RNNPolicy:
    """The evolved controller as a rollout policy: sensor readings -> wheel speeds.

    `activities` holds the last step's (N, 50) neuron activities, for recording;
    `reflex_steps` (N,) counts each row's steps on which the reflex changed the command."""

    def __init__(
        self,
        genomes: np.ndarray,
        rows_per_genome: int = 1,
        ablation: str | Ablation = Ablation.NONE,
        ablation_seed: int = 0,
        task: TaskConfig = DEFAULT_TASK,
    ) -> None:
        self.controller = Controller(
            genomes,
            rows_per_genome=rows_per_genome,
            ablation=ablation,
            ablation_seed=ablation_seed,
            task=task,
        )
        self.activities = np.zeros((self.controller.n_rows, N_NEURONS))
        self.reflex_steps = np.zeros(self.controller.n_rows, np.int64)
        self.trial_seeds: np.ndarray | None = None

    def reset(self, ids: np.ndarray) -> None:
        """New trials start in rows `ids` (the rollout protocol): only those rows' network
        state, ablation generators (from `trial_seeds`, where set) and reflex counts restart."""
        ids = np.asarray(ids, np.int64).reshape(-1)
        seeds = None if self.trial_seeds is None else [int(self.trial_seeds[i]) for i in ids]
        self.controller.reset_rows(ids, seeds)
        self.reflex_steps[ids] = 0

    def __call__(self, readings: Readings, ids: np.ndarray) -> np.ndarray:
        x = network_inputs(readings.ranges, readings.accel, readings.image)
        wheels, self.activities = self.controller.step_inputs(x)
        self.reflex_steps[ids] += self.controller.reflex_active[ids]
        return wheels[ids]


class WithReflex:
    """Any policy's wheel speeds with the robot's avoidance reflex added, as the controller adds
    it to the network's (tmaze_controller.avoidance); for the oracle and the baselines, so that
    every robot in the study has the same reflex. Counts `reflex_steps` like RNNPolicy."""

    def __init__(self, policy: Policy, n: int, task: TaskConfig = DEFAULT_TASK) -> None:
        self.policy = policy
        self.reflex_steps = np.zeros(n, np.int64)
        self.tables = task_reflex_tables(task)

    def reset(self, ids: np.ndarray) -> None:
        self.policy.reset(ids)
        self.reflex_steps[ids] = 0

    def __call__(self, readings: Readings, ids: np.ndarray) -> np.ndarray:
        wheels = self.policy(readings, ids)
        avoidance = avoidance_wheel_speeds(proximity_input(readings.ranges[ids]), self.tables)
        command, changed = wheel_command(wheels, avoidance)
        self.reflex_steps[ids] += changed
        return command


class ConstantDrive:
    """No network at all: both wheels of each row at one constant speed (rad/s), one for all
    rows or one per row. Under `WithReflex` it is the blind robot of the reactive controls
    (tmaze_analysis.reactive): whatever it scores, the body, the reflex and the doors score
    without memory."""

    def __init__(self, speed: float | np.ndarray) -> None:
        self.speed = np.asarray(speed, float)
        if self.speed.ndim > 1 or not np.isfinite(self.speed).all():
            raise ValueError(f"constant drive speeds must be finite, one or one per row: {speed}")

    def reset(self, ids: np.ndarray) -> None:
        """Nothing to forget."""

    def __call__(self, readings: Readings, ids: np.ndarray) -> np.ndarray:
        speed = self.speed if self.speed.ndim == 0 else self.speed[ids]
        return np.repeat(np.broadcast_to(speed, (len(ids),))[:, None], 2, axis=1)
