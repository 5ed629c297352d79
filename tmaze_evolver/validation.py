"""Choosing a run's agent on fresh seeds, not by its luckiest training score.

Best-so-far is the maximum of thousands of noisy few-trial means, so it overstates the genome
that reached it. A run therefore keeps the best genome of each of its last generations (the
candidates), and once it has finished re-evaluates every candidate on validation seeds no
generation was trained on; the agent is the candidate of highest validation mean.

    run_dir/candidates.npz     genomes (K, 7150), generation (K,), training fitness (K,)
    run_dir/validation.json    the seeds, every candidate's validation scores, the choice
    run_dir/agent_genome.json  the chosen genome (tmaze-genome v1 plus fitness fields)
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tmaze_controller.genome import JSON_FORMAT, JSON_LAYOUT, JSON_VERSION
from tmaze_evolver.checkpoint import atomic_write_bytes, json_bytes, read_json
from tmaze_evolver.evaluation import Evaluator
from tmaze_sim.errors import UserError

CANDIDATES_NAME = "candidates.npz"
VALIDATION_NAME = "validation.json"
AGENT_NAME = "agent_genome.json"

# Keeps validation seeds apart from the generations' trial seeds of the same run seed.
_VALIDATION_SPAWN_KEY = 0x76616C  # "val"


def validation_seeds(run_seed: int, n_trials: int) -> np.ndarray:
    """(n_trials,) int64 trial seeds of a run's validation, a stream of their own."""
    sequence = np.random.SeedSequence([run_seed], spawn_key=(_VALIDATION_SPAWN_KEY,))
    return sequence.generate_state(n_trials, dtype=np.uint32).astype(np.int64)


@dataclass
class Candidates:
    """The best genome of each of the last `capacity` generations, oldest first."""

    capacity: int
    genomes: np.ndarray  # (K, L)
    generations: np.ndarray  # (K,) int64
    fitness: np.ndarray  # (K,) training fitness (mean over the generation's trials)

    @classmethod
    def empty(cls, capacity: int, genome_length: int) -> Candidates:
        return cls(capacity, np.zeros((0, genome_length)), np.zeros(0, np.int64), np.zeros(0))

    def add(self, generation: int, genome: np.ndarray, fitness: float) -> None:
        """Append a generation's best, dropping the oldest beyond capacity."""
        keep = slice(-self.capacity, None)
        self.genomes = np.vstack([self.genomes, genome[None]])[keep]
        self.generations = np.append(self.generations, generation)[keep]
        self.fitness = np.append(self.fitness, fitness)[keep]

    def before(self, generation: int) -> Candidates:
        """Only the candidates of generations before `generation` (what a checkpoint covers)."""
        kept = self.generations < generation
        return Candidates(
            self.capacity, self.genomes[kept], self.generations[kept], self.fitness[kept]
        )

    def save(self, run_dir: Path) -> None:
        buffer = io.BytesIO()
        np.savez(buffer, genomes=self.genomes, generations=self.generations, fitness=self.fitness)
        atomic_write_bytes(Path(run_dir) / CANDIDATES_NAME, buffer.getvalue())

    @classmethod
    def load(cls, run_dir: Path, capacity: int, genome_length: int) -> Candidates:
        """The run's candidates (none if the file is absent); never unpickles."""
        path = Path(run_dir) / CANDIDATES_NAME
        if not path.is_file():
            return cls.empty(capacity, genome_length)
        with np.load(path, allow_pickle=False) as data:
            return cls(
                capacity,
                np.asarray(data["genomes"], np.float64),
                np.asarray(data["generations"], np.int64),
                np.asarray(data["fitness"], np.float64),
            )


def choose_agent(
    candidates: Candidates,
    evaluator: Evaluator,
    seeds: np.ndarray,
    max_steps: int,
) -> dict[str, Any]:
    """Evaluate every candidate on `seeds`; the choice is the highest validation mean (the
    later generation on a tie). Returns the validation record (JSON-ready)."""
    if len(candidates.generations) == 0:
        raise UserError("no candidates to validate: the run has no finished generation")
    result = evaluator.evaluate(candidates.genomes, seeds, max_steps)
    means = result.fitness.mean(axis=1)
    order = np.lexsort((candidates.generations, means))
    chosen = int(order[-1])
    return {
        "seeds": [int(s) for s in seeds],
        "max_steps": int(max_steps),
        "candidates": [
            {
                "generation": int(g),
                "training_fitness": float(f),
                "validation_fitness_mean": float(result.fitness[i].mean()),
                "validation_fitness_sd": float(result.fitness[i].std(ddof=1))
                if result.n_trials > 1
                else 0.0,
                "validation_steps_mean": float(result.steps[i].mean()),
                "validation_rewards_mean": float(result.rewards[i].mean()),
            }
            for i, (g, f) in enumerate(zip(candidates.generations, candidates.fitness, strict=True))
        ],
        "chosen": chosen,
    }


def write_agent(run_dir: Path, candidates: Candidates, record: dict[str, Any]) -> None:
    """validation.json and agent_genome.json for the chosen candidate."""
    run_dir = Path(run_dir)
    chosen = record["chosen"]
    summary = record["candidates"][chosen]
    document = {
        "format": JSON_FORMAT,
        "version": JSON_VERSION,
        "layout": JSON_LAYOUT,
        "genome": candidates.genomes[chosen].tolist(),
        "generation": summary["generation"],
        "training_fitness": summary["training_fitness"],
        "validation_fitness_mean": summary["validation_fitness_mean"],
        "validation_trials": len(record["seeds"]),
    }
    atomic_write_bytes(run_dir / VALIDATION_NAME, json_bytes(record))
    atomic_write_bytes(run_dir / AGENT_NAME, json.dumps(document).encode())


def read_validation(run_dir: Path) -> dict[str, Any] | None:
    """A run's validation record, or None before its validation."""
    path = Path(run_dir) / VALIDATION_NAME
    return read_json(path) if path.is_file() else None
