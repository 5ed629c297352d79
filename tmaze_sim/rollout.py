"""Run trials to their end on a batch simulator under any policy.

A policy maps the readings of the running trials to their wheel speeds:

    class Policy(Protocol):
        def reset(self, ids): ...                  # new trials start in these rows
        def __call__(self, readings, ids): ...     # -> (len(ids), 2) rad/s

A policy may count, in `reflex_steps` (N,), the steps on which the robot's avoidance reflex
changed its command; its outcomes (`tmaze_sim.outcome.TrialOutcome`) then carry
`reflex_active_fraction` (those steps / steps).

Step k's readings carry stamp k; the command answering them is applied for one control
period; a trial's step count is the number of commands it ran.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np

from .batch import BatchSimulator, Readings
from .events import RowEvents
from .outcome import TrialOutcome, task_outcomes


class Policy(Protocol):
    def reset(self, ids: np.ndarray) -> None: ...

    def __call__(self, readings: Readings, ids: np.ndarray) -> np.ndarray: ...


# on_step(step, ids, readings, wheel_speeds, events): readings of step `step` for trials `ids`,
# the command answering them, and the task events that command's step produced
StepHook = Callable[[int, np.ndarray, Readings, np.ndarray, RowEvents], None]


def reflex_active_fraction(reflex_steps: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """Fraction of a trial's steps on which the reflex changed the command (0 for no steps)."""
    steps = np.asarray(steps, float)
    return np.divide(reflex_steps, steps, out=np.zeros_like(steps), where=steps > 0)


def trial_outcomes(
    sim: BatchSimulator, reflex_steps: np.ndarray | None = None
) -> list[TrialOutcome]:
    """Every trial's outcome; with `reflex_steps` (N,) its reflex_active_fraction."""
    t = sim.task
    fraction = None if reflex_steps is None else reflex_active_fraction(reflex_steps, t.steps)
    return task_outcomes(t, sim.seeds.tolist(), fraction)


def run_trials(
    sim: BatchSimulator,
    policy: Policy,
    seeds: np.ndarray,
    on_step: StepHook | None = None,
    on_events: Callable[[RowEvents], None] | None = None,
) -> list[TrialOutcome]:
    """Reset every row of `sim` with `seeds`, run until each trial ends, return outcomes.
    `on_events(events)`, for a caller that needs only the task events, is called after every
    step without the copy of the readings that `on_step` gets."""
    readings = sim.reset(seeds)
    policy.reset(np.arange(sim.n))
    wheels = np.zeros((sim.n, 2))
    while (ids := sim.active).size:
        wheels[ids] = policy(readings, ids)
        if on_step is None:
            readings, events = sim.step(wheels, ids)
            if on_events is not None:
                on_events(events)
        else:
            step = int(sim.task.steps[ids[0]])
            snapshot = _copy_rows(readings, ids)
            readings, events = sim.step(wheels, ids)
            on_step(step, ids, snapshot, wheels[ids].copy(), events)
    return trial_outcomes(sim, getattr(policy, "reflex_steps", None))


def _copy_rows(r: Readings, ids: np.ndarray) -> Readings:
    return Readings(r.ranges[ids], r.accel[ids], r.image[ids], r.pose[ids], r.twist[ids])
