"""Generational genetic algorithm in ask/tell form (paper, section "Evolutionary algorithm").

The algorithm knows nothing of robots: it breeds real-valued genomes of a fixed length from one
fitness value per genome. Each generation the top 10 % are kept unchanged (and re-evaluated, so
a lucky elite cannot coast on one good score); the other 90 % are bred by linear ranking
selection of two parents, two-point crossover and Gaussian mutation whose standard deviation
decays with the generation index (paper eq. 2).

All randomness comes from one ``np.random.Generator``, so a run is a pure function of its seed,
and the generator's state is part of the checkpoint, so a resumed run equals an uninterrupted one.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from tmaze_controller.genome import GENOME_LENGTH
from tmaze_sim.errors import UserError

if TYPE_CHECKING:
    from tmaze_evolver.strategy import SearchSetup

# Paper eq. 2: mutation_std = 0.3 * 50 / (50 + m); the 50 is the generation at which it has halved.
MUTATION_STD_HALVING_GENERATION = 50.0

# Mixed into the generator's seed so that its stream never coincides with another
# SeedSequence built from the same integer: SeedSequence(s) equals SeedSequence([s, 0]), which is
# exactly the trial-seed sequence of generation 0 (see evaluation.trial_seeds_for_generation).
_GA_SPAWN_KEY = 0x6761  # "ga"

_BIT_GENERATOR = "PCG64"


def linear_ranking_probabilities(n: int, selection_pressure: float = 1.5) -> np.ndarray:
    """Baker's linear ranking: selection probability of each rank, rank 0 the worst.

    p_i = (2 - s) / n + 2 i (s - 1) / (n (n - 1)), i = 0 (worst) .. n - 1 (best).
    The best is chosen s times as often as the average genome and the worst 2 - s times, so
    s = 1 is no selection and s = 2 never picks the worst. The paper names linear ranking but no
    pressure; 1.5, the middle of Baker's range, is our default.
    """
    if n < 1:
        raise ValueError(f"linear ranking needs at least one genome, got n={n}")
    if not 1.0 <= selection_pressure <= 2.0:
        raise ValueError(f"selection_pressure must lie in [1, 2], got {selection_pressure}")
    if n == 1:
        return np.ones(1)
    ranks = np.arange(n, dtype=np.float64)
    s = float(selection_pressure)
    return (2.0 - s) / n + 2.0 * ranks * (s - 1.0) / (n * (n - 1))


def two_point_crossover(
    parent_a: np.ndarray, parent_b: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """Child = a[:c1] + b[c1:c2] + a[c2:], with cut points 0 < c1 < c2 < L drawn uniformly.

    Keeping both cuts strictly inside the genome makes all three segments non-empty, so every
    child really mixes both parents (a cut at 0 or L would degrade to one-point crossover).
    """
    a = np.asarray(parent_a, dtype=np.float64)
    b = np.asarray(parent_b, dtype=np.float64)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError(f"parents must be 1-D and of one shape, got {a.shape} and {b.shape}")
    if a.size < 3:
        raise ValueError(f"two-point crossover needs at least 3 genes, got {a.size}")
    c1, c2 = np.sort(rng.choice(np.arange(1, a.size), size=2, replace=False))
    child = a.copy()
    child[c1:c2] = b[c1:c2]
    return child


def mutation_std(generation: int, std0: float = 0.3) -> float:
    """Paper eq. 2: std0 * 50 / (50 + m), m the generation index (0 for the first generation)."""
    if generation < 0:
        raise ValueError(f"generation must be >= 0, got {generation}")
    return std0 * MUTATION_STD_HALVING_GENERATION / (MUTATION_STD_HALVING_GENERATION + generation)


def gaussian_mutation(
    genome: np.ndarray, rate: float, std: float, rng: np.random.Generator
) -> np.ndarray:
    """A copy of genome; each gene independently, with probability rate, gets N(0, std^2) added."""
    if not 0.0 <= rate <= 1.0:
        raise ValueError(f"mutation rate must lie in [0, 1], got {rate}")
    if std < 0.0:
        raise ValueError(f"mutation std must be >= 0, got {std}")
    mutated = np.array(genome, dtype=np.float64)
    mask = rng.random(mutated.shape) < rate
    # Draw noise only for the chosen genes: about 6 % of 7150 per child instead of all of them.
    mutated[mask] += rng.normal(0.0, std, size=int(mask.sum()))
    return mutated


def initial_population(
    n: int, genome_length: int, rng: np.random.Generator, scale: float = 0.3
) -> np.ndarray:
    """(n, genome_length) genes drawn i.i.d. from N(0, scale^2); the default scale is 0.3.

    Why 0.3 for the tanh RNN (91 inputs in [0, 1], mean square about 0.3 as pixels dominate;
    50 neurons; 2 wheel outputs): a neuron's input drive then has a spread of about
    0.3 * sqrt(91 * 0.3) ~ 1.5 and the recurrent gain is 0.3 * sqrt(49) ~ 2, so the untrained
    network is input-driven with varied, partly saturated activity (synaptic input spread ~2.3,
    rms activity ~0.8) and the wheel commands spread by about 0.3 * sqrt(50) * 0.8 ~ 1.7 rad/s:
    most initial robots move and steer differently. Half that scale makes them crawl
    (~0.7 rad/s); U(-1, 1) (std 0.58) saturates most neurons and pins wheels at the clip limits.
    It also equals the paper's first mutation step, so early mutations are of the weights' order.
    """
    if n < 1 or genome_length < 1:
        raise ValueError(f"need n >= 1 and genome_length >= 1, got {n} and {genome_length}")
    if scale < 0.0:
        raise ValueError(f"scale must be >= 0, got {scale}")
    return rng.normal(0.0, scale, size=(n, genome_length))


def population_from(start: np.ndarray, config: GAConfig, rng: np.random.Generator) -> np.ndarray:
    """A first population bred from one genome (--init-from): the genome itself, then mutants
    of it by the GA's own mutation at generation 0's step."""
    start = np.asarray(start, np.float64)
    if start.shape != (config.genome_length,):
        raise ValueError(f"the start genome needs {config.genome_length} genes, got {start.shape}")
    std = mutation_std(0, config.mutation_std0)
    mutants = [
        gaussian_mutation(start, config.mutation_rate, std, rng)
        for _ in range(1, config.population)
    ]
    return np.stack([start, *mutants])


@dataclass(frozen=True)
class GAConfig:
    """Genetic-algorithm parameters; the defaults are the paper's ("Evolutionary algorithm").

    crossover_rate is the probability that a non-elite child is made by two-point crossover of its
    two parents rather than copied from the first; the paper applies crossover to all of them (1.0).
    """

    population: int = 50
    genome_length: int = GENOME_LENGTH
    elite_fraction: float = 0.1
    mutation_rate: float = 0.06
    mutation_std0: float = 0.3
    selection_pressure: float = 1.5
    crossover_rate: float = 1.0
    init_scale: float = 0.3

    def __post_init__(self) -> None:
        if self.population < 2:
            raise UserError(f"population must be >= 2, got {self.population}")
        if self.genome_length < 3:
            raise UserError(f"genome_length must be >= 3 (crossover), got {self.genome_length}")
        if not 0.0 <= self.elite_fraction < 1.0:
            raise UserError(f"elite_fraction must lie in [0, 1), got {self.elite_fraction}")
        for name in ("mutation_rate", "crossover_rate"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise UserError(f"{name} must lie in [0, 1], got {getattr(self, name)}")
        if not 1.0 <= self.selection_pressure <= 2.0:
            raise UserError(f"selection_pressure must lie in [1, 2], got {self.selection_pressure}")
        if self.mutation_std0 < 0.0 or self.init_scale < 0.0:
            raise UserError("mutation_std0 and init_scale must be >= 0")

    @property
    def n_elites(self) -> int:
        """Elites kept unchanged: elite_fraction of the population, rounded half up (50 -> 5)."""
        return int(np.floor(self.population * self.elite_fraction + 0.5))

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form."""
        return asdict(self)


class GeneticAlgorithm:
    """Ask/tell generational GA with elitism, linear ranking, two-point crossover and mutation.

    ask() returns the population to evaluate; asking again before tell() returns the same
    population (no randomness is consumed), so a failed evaluation can simply be retried.
    tell(fitness) records the scores and breeds the next generation.
    """

    def __init__(self, config: GAConfig, seed: int, start: np.ndarray | None = None) -> None:
        if seed < 0:
            raise UserError(f"seed must be >= 0, got {seed}")
        self.config = config
        self._rng = np.random.Generator(
            np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(_GA_SPAWN_KEY,)))
        )
        if start is None:
            self._population = initial_population(
                config.population, config.genome_length, self._rng, config.init_scale
            )
        else:
            self._population = population_from(start, config, self._rng)
        self.generation = 0
        self.best_genome: np.ndarray | None = None
        self.best_fitness: float | None = None
        self.best_generation: int | None = None

    Settings = GAConfig  # the registry's view (tmaze_evolver.strategy)

    @classmethod
    def create(cls, settings: Mapping[str, Any], setup: SearchSetup) -> GeneticAlgorithm:
        """The registry's constructor: settings are GAConfig's other fields."""
        return cls(_config_of(settings, setup), setup.seed, setup.start)

    @classmethod
    def restore(
        cls,
        settings: Mapping[str, Any],
        setup: SearchSetup,
        arrays: Mapping[str, np.ndarray],
        meta: Mapping[str, Any],
    ) -> GeneticAlgorithm:
        """The registry's from_state: seed and start are in the checkpoint's generator and
        population already."""
        return cls.from_state(_config_of(settings, setup), dict(arrays), dict(meta))

    def ask(self) -> np.ndarray:
        """The whole current population, (P, L) float64 (elites first after generation 0)."""
        return self._population.copy()

    def tell(self, fitness: np.ndarray) -> None:
        """Record one fitness per genome of the last ask() and breed the next generation."""
        fitness = np.asarray(fitness, dtype=np.float64)
        if fitness.shape != (self.config.population,):
            raise ValueError(
                f"expected {self.config.population} fitness values, got shape {fitness.shape}"
            )
        if not np.all(np.isfinite(fitness)):
            raise ValueError("fitness values must be finite")
        self._record_best(fitness)
        self._population = self._breed(fitness)
        self.generation += 1

    def _record_best(self, fitness: np.ndarray) -> None:
        best = int(np.argmax(fitness))
        if self.best_fitness is None or fitness[best] > self.best_fitness:
            self.best_fitness = float(fitness[best])
            self.best_genome = self._population[best].copy()
            self.best_generation = self.generation

    def _breed(self, fitness: np.ndarray) -> np.ndarray:
        cfg = self.config
        # Stable sort: equal fitness is ranked by index, so breeding is deterministic.
        best_first = np.argsort(-fitness, kind="stable")
        worst_first = best_first[::-1]
        elites = self._population[best_first[: cfg.n_elites]]
        n_children = cfg.population - cfg.n_elites
        probabilities = linear_ranking_probabilities(cfg.population, cfg.selection_pressure)
        # Roulette sampling with replacement over ranks (0 = worst), mapped back to genomes;
        # a genome may be drawn as both parents, as in the standard generational GA.
        parent_ranks = self._rng.choice(cfg.population, size=(n_children, 2), p=probabilities)
        crosses = self._rng.random(n_children) < cfg.crossover_rate
        std = mutation_std(self.generation, cfg.mutation_std0)
        children = np.empty((n_children, cfg.genome_length))
        for c in range(n_children):
            a = self._population[worst_first[parent_ranks[c, 0]]]
            b = self._population[worst_first[parent_ranks[c, 1]]]
            child = two_point_crossover(a, b, self._rng) if crosses[c] else a
            children[c] = gaussian_mutation(child, cfg.mutation_rate, std, self._rng)
        return np.concatenate([elites, children])

    def state_dict(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """(arrays for .npz, JSON-serialisable meta incl. the rng state) for a checkpoint."""
        best = self.best_genome if self.best_genome is not None else np.empty(0)
        arrays = {"population": self._population.copy(), "best_genome": best.copy()}
        meta = {
            "generation": self.generation,
            "best_fitness": self.best_fitness,
            "best_generation": self.best_generation,
            "rng_state": self._rng.bit_generator.state,
        }
        return arrays, meta

    @classmethod
    def from_state(
        cls, config: GAConfig, arrays: dict[str, np.ndarray], meta: dict[str, Any]
    ) -> GeneticAlgorithm:
        """Rebuild a GA exactly as state_dict() saw it; continuing equals never having stopped."""
        population = np.asarray(arrays["population"], dtype=np.float64)
        if population.shape != (config.population, config.genome_length):
            raise ValueError(
                f"checkpoint population has shape {population.shape}, "
                f"config wants {(config.population, config.genome_length)}"
            )
        rng_state = meta["rng_state"]
        if rng_state.get("bit_generator") != _BIT_GENERATOR:
            raise ValueError(f"checkpoint rng is {rng_state.get('bit_generator')!r}, not PCG64")
        ga = cls.__new__(cls)
        ga.config = config
        ga._rng = np.random.Generator(np.random.PCG64())
        ga._rng.bit_generator.state = rng_state
        ga._population = population.copy()
        ga.generation = int(meta["generation"])
        best = np.asarray(arrays["best_genome"], dtype=np.float64)
        has_best = meta["best_fitness"] is not None
        if has_best and best.shape != (config.genome_length,):
            raise ValueError(f"checkpoint best_genome has shape {best.shape}")
        ga.best_genome = best.copy() if has_best else None
        ga.best_fitness = float(meta["best_fitness"]) if has_best else None
        ga.best_generation = int(meta["best_generation"]) if has_best else None
        return ga


def _config_of(settings: Mapping[str, Any], setup: SearchSetup) -> GAConfig:
    """The GAConfig of the registry's settings (every field but the setup's two)."""
    return GAConfig(
        **{**settings, "population": setup.population, "genome_length": setup.genome_length}
    )
