"""Whether a network can hold a state: the gain of its recurrent weights, how fast eq. 1 driven
by one trial's own inputs forgets a small difference in its state, and how saturated its units
run (docs/design.md §7).

    inputs, activity = trial_record(genome, seed=0)   # one closed-loop trial: (T, 91), (T, 50)
    spectral_radius(genome)                           # of W_rr, its unused diagonal zeroed
    lyapunov_exponent(genome, inputs)                 # per control step: > 0 chaotic
    saturated_share(activity)                         # of unit-steps with |R| above 0.95

The exponent is the largest finite-time Lyapunov exponent of the state update replayed open
loop on the trial's inputs (Benettin's method): a copy of the state displaced by DELTA is
stepped beside it, the displacement's growth is logged and the copy brought back to DELTA
every step. A network whose state survives a lap has an exponent below zero only where a
latch holds it (tmaze_controller.circuit); a chaotic one, above zero, forgets any state in
about 1 / exponent steps times the log of the state's scale over DELTA.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from tmaze_controller.genome import N_INPUTS, N_NEURONS, validate_genome
from tmaze_controller.network import rnn_step_joined, unpack_genomes
from tmaze_sim import libm
from tmaze_sim.task_config import TaskConfig

if TYPE_CHECKING:
    from tmaze_sim.batch import Readings
    from tmaze_sim.events import RowEvents

DEFAULT_TASK = TaskConfig()

SENSOR_READINGS = ("ranges", "accel", "image")  # the Readings fields the inputs are made of
DELTA = 1e-8  # the displacement, far below any difference a trial makes
SATURATED = 0.95  # |R| above this: tanh'(synIn) below 0.1


def spectral_radius(genome: np.ndarray) -> float:
    """The largest |eigenvalue| of W_rr with its diagonal zeroed (eq. 1 does not use it). LAPACK
    computes it, with kernels chosen for the CPU: a figure to 6 digits, in no bit-for-bit
    comparison."""
    w_rr = unpack_genomes(validate_genome(genome)[None]).w_rr[0].copy()
    np.fill_diagonal(w_rr, 0.0)
    return float(np.max(np.abs(np.linalg.eigvals(w_rr))))


def lyapunov_exponent(genome: np.ndarray, inputs: np.ndarray, delta: float = DELTA) -> float:
    """The largest finite-time Lyapunov exponent per control step of eq. 1 on `inputs` (T, 91),
    from R(0) = 0 and a displacement of `delta` shared equally by every neuron; NaN for no
    steps. The displacement's length is an exactly rounded sum and its log the C library's,
    so the figure does not depend on the CPU (docs/design.md §2.2)."""
    x = np.asarray(inputs, np.float64)
    if x.ndim != 2 or x.shape[1] != N_INPUTS:
        raise ValueError(f"inputs must have shape (steps, {N_INPUTS}), got {x.shape}")
    if not len(x):
        return float("nan")
    weights = unpack_genomes(validate_genome(genome)[None], rows_per_genome=2)
    r = np.zeros((2, N_NEURONS))
    r[1] = delta / np.sqrt(N_NEURONS)
    u = np.zeros((2, N_INPUTS + N_NEURONS))
    logs = np.empty(len(x))
    for t, step_inputs in enumerate(x):
        u[:, :N_INPUTS] = step_inputs
        u[:, N_INPUTS:] = r
        rnn_step_joined(weights, u, r)
        gap = r[1] - r[0]
        size = math.sqrt(math.fsum(gap * gap))
        if size == 0.0:  # the copy fell onto the state itself: this step forgot all of it
            logs[t] = libm.log(np.finfo(float).tiny / delta)
            gap, size = np.ones(N_NEURONS), math.sqrt(N_NEURONS)
        else:
            logs[t] = libm.log(size / delta)
        r[1] = r[0] + gap * (delta / size)
    return float(np.mean(logs))


def saturated_share(activity: np.ndarray, threshold: float = SATURATED) -> float:
    """The share of unit-steps of `activity` (T, 50) with |R| above `threshold`."""
    a = np.asarray(activity, float)
    return float(np.mean(np.abs(a) > threshold)) if a.size else float("nan")


def trial_record(
    genome: np.ndarray, seed: int, max_steps: int | None = None, task: TaskConfig = DEFAULT_TASK
) -> tuple[np.ndarray, np.ndarray]:
    """The network's inputs (T, 91) and activity (T, 50) over one closed-loop trial of the
    genome (the fast evaluator's trial, a batch of one)."""
    from tmaze_controller.policy import RNNPolicy
    from tmaze_controller.sensors import network_inputs
    from tmaze_sim.batch import BatchSimulator
    from tmaze_sim.rollout import run_trials
    from tmaze_sim.task_config import TIMEOUT_STEPS

    sim = BatchSimulator(1, max_steps=max_steps or TIMEOUT_STEPS, nthread=1, task=task)
    policy = RNNPolicy(validate_genome(genome)[None], task=task)
    readings: list[Readings] = []
    activity: list[np.ndarray] = []

    def record(
        step: int, ids: np.ndarray, seen: Readings, wheels: np.ndarray, events: RowEvents
    ) -> None:
        readings.append(seen)  # the rollout's own copy of this step's readings
        activity.append(policy.activities[0].copy())

    run_trials(sim, policy, np.array([seed]), on_step=record)
    if not readings:
        return np.empty((0, N_INPUTS)), np.empty((0, N_NEURONS))
    # every step's inputs in one pass, as the controller computed them row by row
    inputs = network_inputs(
        *(np.concatenate([getattr(r, name) for r in readings]) for name in SENSOR_READINGS)
    )
    return inputs, np.array(activity)
