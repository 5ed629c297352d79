"""The fast in-process evaluator: a whole population's trials on one batch simulator.

Rows are genome-major (row = genome * trials + trial); each row's trial runs until it ends on
its own, and the RNN of every row is stepped together (`tmaze_controller.Controller`), on the
same physics, task and network code the ROS nodes use.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from tmaze_controller.ablation import Ablation
from tmaze_controller.genome import validate_genomes
from tmaze_controller.policy import RNNPolicy
from tmaze_sim.batch import DEFAULT_TASK, BatchSimulator
from tmaze_sim.outcome import TrialOutcome
from tmaze_sim.rollout import StepHook, run_trials
from tmaze_sim.task_config import TaskConfig

from .evaluation import EvaluationResult


class FastEvaluator:
    """`Evaluator` back-end (see evaluation.py) on all cores of this machine (nthread=0) or on
    nthread of them.

    `evaluate` runs the population in lanes, one batch simulator on one core per lane (the
    genomes split between them), each lane in its own Python thread: the physics and the
    compiled sensing and control kernels release the GIL, so a lane's numpy glue overlaps the
    other lanes' physics instead of leaving cores idle. A row's trial does not depend on which
    rows share its batch, so the outcomes are those of one batch. `run` uses one batch on every
    core, as it returns the one policy and calls the step hook in order."""

    def __init__(
        self,
        nthread: int = 0,
        ablation: str | Ablation = Ablation.NONE,
        task: TaskConfig = DEFAULT_TASK,
    ) -> None:
        self.nthread = nthread
        self.ablation = ablation
        self.task = task
        self._sims: dict[int, BatchSimulator] = {}
        self._lane_sims: dict[tuple[int, ...], list[BatchSimulator]] = {}
        self._pool: ThreadPoolExecutor | None = None
        self._pool_size = 0

    @property
    def lanes(self) -> int:
        """How many lanes `evaluate` runs."""
        return self.nthread or os.cpu_count() or 1

    def simulator(self, n: int, max_steps: int) -> BatchSimulator:
        """A batch simulator of n rows, built once and reused across generations."""
        if n not in self._sims:
            self._sims = {
                n: BatchSimulator(n, max_steps=max_steps, nthread=self.nthread, task=self.task)
            }
        sim = self._sims[n]
        sim.task.max_steps = max_steps
        return sim

    def run(
        self,
        genomes: np.ndarray,
        trial_seeds: np.ndarray,
        max_steps: int,
        on_step: StepHook | None = None,
        ablation_seed: int = 0,
    ) -> tuple[list[TrialOutcome], RNNPolicy]:
        """Run every genome on every trial seed; per-row outcomes (genome-major) and the policy."""
        genomes = validate_genomes(genomes)
        seeds = np.asarray(trial_seeds, np.int64).reshape(-1)
        if max_steps < 1:
            raise ValueError(f"max_steps must be at least 1, got {max_steps}")
        p, t = len(genomes), len(seeds)
        policy = RNNPolicy(
            genomes,
            rows_per_genome=t,
            ablation=self.ablation,
            ablation_seed=ablation_seed,
            task=self.task,
        )
        row_seeds = np.tile(seeds, p)
        policy.trial_seeds = row_seeds
        outcomes = run_trials(self.simulator(p * t, max_steps), policy, row_seeds, on_step)
        return outcomes, policy

    def evaluate(
        self, genomes: np.ndarray, trial_seeds: np.ndarray, max_steps: int
    ) -> EvaluationResult:
        genomes = validate_genomes(genomes)
        seeds = np.asarray(trial_seeds, np.int64).reshape(-1)
        lanes = min(self.lanes, len(genomes))
        if lanes < 2:
            outcomes, _ = self.run(genomes, seeds, max_steps)
        else:
            outcomes = self._run_lanes(genomes, seeds, max_steps, lanes)
        return result_from_outcomes(outcomes, len(genomes), len(seeds))

    def _run_lanes(
        self, genomes: np.ndarray, seeds: np.ndarray, max_steps: int, lanes: int
    ) -> list[TrialOutcome]:
        """Outcomes (genome-major) of every genome on every seed, run in `lanes` lanes."""
        if max_steps < 1:
            raise ValueError(f"max_steps must be at least 1, got {max_steps}")
        parts = np.array_split(np.arange(len(genomes)), lanes)
        sizes = tuple(len(p) * len(seeds) for p in parts)
        if sizes not in self._lane_sims:
            self._lane_sims = {
                sizes: [BatchSimulator(n, max_steps, nthread=1, task=self.task) for n in sizes]
            }
        if self._pool is None or self._pool_size != lanes:
            self._pool = ThreadPoolExecutor(lanes, thread_name_prefix="tmaze-lane")
            self._pool_size = lanes
        pool = self._pool

        def lane(k: int) -> list[TrialOutcome]:
            sim = self._lane_sims[sizes][k]
            sim.task.max_steps = max_steps
            policy = RNNPolicy(
                genomes[parts[k]],
                rows_per_genome=len(seeds),
                ablation=self.ablation,
                task=self.task,
            )
            policy.trial_seeds = np.tile(seeds, len(parts[k]))
            return run_trials(sim, policy, policy.trial_seeds)

        return [o for part in pool.map(lane, range(lanes)) for o in part]


def result_from_outcomes(
    outcomes: Sequence[TrialOutcome], n_genomes: int, n_trials: int
) -> EvaluationResult:
    """Genome-major per-trial outcomes -> (P, T) arrays."""

    def grid(values: list[float] | list[int], dtype: type) -> np.ndarray:
        return np.array(values, dtype).reshape(n_genomes, n_trials)

    o = outcomes
    seqs = [x.reward_sequence for x in o]
    return EvaluationResult(
        fitness=grid([x.fitness for x in o], float),
        steps=grid([x.steps for x in o], np.int64),
        rewards=grid([x.rewards for x in o], np.int64),
        repeats=grid([x.repeats for x in o], np.int64),
        reward_visits=grid([x.reward_visits for x in o], np.int64),
        routes_completed=grid([x.routes_completed for x in o], np.int64),
        reward_sequences=[seqs[g * n_trials : (g + 1) * n_trials] for g in range(n_genomes)],
    )
