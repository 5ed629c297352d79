"""`tmaze trial`: one trial of the oracle or of an evolved genome."""

from __future__ import annotations

import numpy as np

from tmaze_sim.batch import BatchSimulator
from tmaze_sim.oracle import OraclePolicy
from tmaze_sim.rollout import Policy, run_trials


def make_policy(route: list[int] | None, genome: str | None, n: int = 1) -> Policy:
    """The oracle on `route`, or the RNN controller with the genome in file `genome`."""
    if route is not None:
        return OraclePolicy([route] * n)
    from tmaze_controller.genome import load_genome
    from tmaze_evolver.fast import RNNPolicy

    return RNNPolicy(np.repeat(load_genome(genome)[None], n, axis=0))


def run_trial(
    policy: list[int] | None = None, genome: str | None = None, seed: int = 0, steps: int = 5000
) -> dict:
    """Outcome of one trial (see tmaze_sim.rollout.trial_outcomes) with the policy named."""
    if steps < 1:
        raise ValueError(f"--steps must be at least 1, got {steps}")
    sim = BatchSimulator(1, max_steps=steps, nthread=1)
    outcome = run_trials(sim, make_policy(policy, genome), np.array([seed]))[0]
    name = f"route:{','.join(map(str, policy))}" if policy is not None else f"genome:{genome}"
    return {"policy": name, **outcome}
