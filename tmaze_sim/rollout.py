"""Run trials to their end on a batch simulator under any policy.

A policy maps the readings of the running trials to their wheel speeds:

    class Policy(Protocol):
        def reset(self, ids): ...                  # new trials start in these rows
        def __call__(self, readings, ids): ...     # -> (len(ids), 2) rad/s

A policy may count, in `reflex_steps` (N,), the steps on which the robot's avoidance reflex
changed its command; its outcomes then carry `reflex_active_fraction` (those steps / steps).

Step k's readings carry stamp k; the command answering them is applied for one control
period; a trial's step count is the number of commands it ran.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np

from .batch import BatchSimulator, Readings


class Policy(Protocol):
    def reset(self, ids: np.ndarray) -> None: ...

    def __call__(self, readings: Readings, ids: np.ndarray) -> np.ndarray: ...


# on_step(step, ids, readings, wheel_speeds, events): readings of step `step` for trials `ids`,
# the command answering them, and the task events that command's step produced
StepHook = Callable[[int, np.ndarray, Readings, np.ndarray, list[tuple[int, dict]]], None]


def reflex_active_fraction(reflex_steps: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """Fraction of a trial's steps on which the reflex changed the command (0 for no steps)."""
    steps = np.asarray(steps, float)
    return np.divide(reflex_steps, steps, out=np.zeros_like(steps), where=steps > 0)


def trial_outcomes(sim: BatchSimulator, reflex_steps: np.ndarray | None = None) -> list[dict]:
    """Per trial: fitness, rewards, repeats, reward_visits, routes_completed, steps,
    reward_sequence (arms 1..4 in visiting order, repeats included), and with `reflex_steps`
    (N,) the reflex_active_fraction."""
    t = sim.task
    fit = t.fitness
    outcomes = [
        {
            "seed": int(sim.seeds[i]),
            "fitness": float(fit[i]),
            "rewards": int(t.rewards[i]),
            "repeats": int(t.repeats[i]),
            "reward_visits": int(t.reward_visits[i]),
            "routes_completed": int(t.routes_completed[i]),
            "steps": int(t.steps[i]),
            "reward_sequence": list(t.reward_sequence[i]),
        }
        for i in range(sim.n)
    ]
    if reflex_steps is not None:
        for outcome, fraction in zip(
            outcomes, reflex_active_fraction(reflex_steps, t.steps), strict=True
        ):
            outcome["reflex_active_fraction"] = float(fraction)
    return outcomes


def run_trials(
    sim: BatchSimulator, policy: Policy, seeds: np.ndarray, on_step: StepHook | None = None
) -> list[dict]:
    """Reset every row of `sim` with `seeds`, run until each trial ends, return outcomes."""
    readings = sim.reset(seeds)
    policy.reset(np.arange(sim.n))
    wheels = np.zeros((sim.n, 2))
    while (ids := sim.active).size:
        step = sim.task.steps.copy()
        wheels[ids] = policy(readings, ids)
        if on_step is None:
            readings, _ = sim.step(wheels)
        else:
            snapshot = _copy_rows(readings, ids)
            readings, events = sim.step(wheels)
            on_step(int(step[ids[0]]), ids, snapshot, wheels[ids].copy(), events)
    return trial_outcomes(sim, getattr(policy, "reflex_steps", None))


def _copy_rows(r: Readings, ids: np.ndarray) -> Readings:
    return Readings(r.ranges[ids], r.accel[ids], r.image[ids], r.pose[ids], r.twist[ids])
