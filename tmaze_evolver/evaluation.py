"""The evaluator interface: how the evolution driver asks any back-end to score genomes.

A back-end (the in-process fast evaluator, the ROS graph, a Ray cluster ...) only has to provide
``evaluate(genomes, trial_seeds, max_steps) -> EvaluationResult``. Every genome of a generation is
run on the same trial seeds, so genomes are compared on the same sensor noise and start poses.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

# Trial seeds stay below 2**32: one SeedSequence word, exact in any int64 or double field
# (ROS parameters, JSON, CSV).
_TRIAL_SEED_DTYPE = np.uint32


@dataclass(frozen=True)
class EvaluationResult:
    """Per-trial outcomes of P genomes x T trials (docs/design.md §5); all arrays are (P, T).

    fitness: rewards + routes_completed / reward_visits (0 if no visit) - 0.2 repeats.
    steps: control steps the trial ran (<= max_steps). rewards: distinct rewards obtained (0..4).
    repeats: visits to an already visited arm. reward_visits: all reward visits.
    routes_completed: returns home after a visit. reward_sequences[p][t]: reward arms (1..4) in
    the order visited, repeats included.
    """

    fitness: np.ndarray
    steps: np.ndarray
    rewards: np.ndarray
    repeats: np.ndarray
    reward_visits: np.ndarray
    routes_completed: np.ndarray
    reward_sequences: list[list[list[int]]]

    def __post_init__(self) -> None:
        shape = np.shape(self.fitness)
        if len(shape) != 2:
            raise ValueError(f"fitness must be (genomes, trials), got shape {shape}")
        for name in ("steps", "rewards", "repeats", "reward_visits", "routes_completed"):
            if np.shape(getattr(self, name)) != shape:
                raise ValueError(f"{name} has shape {np.shape(getattr(self, name))}, not {shape}")
        if len(self.reward_sequences) != shape[0] or any(
            len(per_trial) != shape[1] for per_trial in self.reward_sequences
        ):
            raise ValueError(f"reward_sequences must be {shape[0]} lists of {shape[1]} lists")

    @property
    def n_genomes(self) -> int:
        """P, the number of genomes evaluated."""
        return int(np.shape(self.fitness)[0])

    @property
    def n_trials(self) -> int:
        """T, the number of trials per genome."""
        return int(np.shape(self.fitness)[1])

    @property
    def genome_fitness(self) -> np.ndarray:
        """(P,) fitness of each genome: the mean over its trials (paper: average of 5 trials)."""
        return np.asarray(np.mean(self.fitness, axis=1, dtype=np.float64))

    @property
    def genome_steps(self) -> np.ndarray:
        """(P,) mean control steps over each genome's trials."""
        return np.asarray(np.mean(self.steps, axis=1, dtype=np.float64))


class Evaluator(Protocol):
    """Anything that scores genomes: run each genome on each trial seed for at most max_steps."""

    def evaluate(
        self, genomes: np.ndarray, trial_seeds: np.ndarray, max_steps: int
    ) -> EvaluationResult:
        """Score genomes (P, L) float64 on trial_seeds (T,) int64; result arrays are (P, T).

        Must be deterministic: the same genome and trial seed give the same trial, whatever the
        other genomes in the batch, so that runs are reproducible and resumable.
        """
        ...


def trial_seeds_for_generation(run_seed: int, generation: int, n_trials: int) -> np.ndarray:
    """(n_trials,) int64 trial seeds shared by every genome of one generation of one run.

    Derived from SeedSequence([run_seed, generation]) alone, so a resumed run sees the same
    seeds as an uninterrupted one, and each generation gets fresh noise (no overfitting to five
    fixed trials).
    """
    if run_seed < 0 or generation < 0 or n_trials < 1:
        raise ValueError(
            f"need run_seed >= 0, generation >= 0, n_trials >= 1; "
            f"got {run_seed}, {generation}, {n_trials}"
        )
    words = np.random.SeedSequence([run_seed, generation]).generate_state(
        n_trials, dtype=_TRIAL_SEED_DTYPE
    )
    return words.astype(np.int64)


# Mixed into the re-evaluation seeds' SeedSequence: apart from the generation's own trials.
_REEVALUATION_SPAWN_KEY = 0x7265  # "re"


def reevaluation_seeds(run_seed: int, generation: int, n_trials: int) -> np.ndarray:
    """(n_trials,) int64 seeds of a generation's second stage (EvolutionConfig.reevaluate_top):
    the leaders' further trials, shared by them, none of them the generation's first five."""
    if run_seed < 0 or generation < 0 or n_trials < 1:
        raise ValueError(f"need run_seed, generation >= 0, n_trials >= 1; got {n_trials}")
    sequence = np.random.SeedSequence([run_seed, generation], spawn_key=(_REEVALUATION_SPAWN_KEY,))
    return sequence.generate_state(n_trials, dtype=_TRIAL_SEED_DTYPE).astype(np.int64)


def two_stage_fitness(
    first: np.ndarray,
    first_trials: int,
    leaders: np.ndarray,
    second: np.ndarray,
    second_trials: int,
) -> np.ndarray:
    """Genome fitness after a second stage: each leader's mean over both stages' trials (its
    first-stage mean and its second-stage mean weighted by their trials), the rest unchanged."""
    fitness = np.array(first, np.float64)
    total = first_trials + second_trials
    fitness[leaders] = (
        fitness[leaders] * first_trials + np.asarray(second) * second_trials
    ) / total
    return fitness
