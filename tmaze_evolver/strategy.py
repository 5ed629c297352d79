"""Search strategies behind one ask/tell seam, and their registry (docs/design.md §7.1).

    from tmaze_evolver.strategy import SearchSetup, make_strategy
    strategy = make_strategy("sep-cma", {"sigma0": 0.05}, SearchSetup(population=50, seed=3))
    while strategy.generation < 10:
        genomes = strategy.ask()                 # (population, genome length) float64
        strategy.tell(score(genomes))            # one fitness per genome, higher is better
    arrays, meta = strategy.state_dict()         # a checkpoint: .npz arrays and JSON

A strategy is a pure function of its settings, seed and start genome, and of the fitness it is
told, so a run resumed from `state_dict` equals one never stopped, bit for bit. Each entry of
`STRATEGIES` names the module and class of one algorithm and the extra that provides its
library, imported only when a run uses it (`tmaze --help` imports no JAX). The paper's genetic
algorithm (tmaze_evolver.ga) keeps its own settings, `EvolutionConfig.ga`; every other strategy
takes a dataclass of its own, stored as `EvolutionConfig.strategy_settings`, and shares the GA
section's population and genome length.

The library strategies (pycma's, evosax's) hold state that only pickle would save, and loading a
file must never run code, so they are checkpointed as what they were told: `ReplayedStrategy`
rebuilds the library's object from the seed and replays the recorded fitness, one generation at
a time, which costs milliseconds a generation against the seconds of evaluating it.
"""

from __future__ import annotations

import importlib
import importlib.util
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any, Protocol

import numpy as np

from tmaze_controller.genome import GENOME_LENGTH
from tmaze_sim.errors import UserError


class Strategy(Protocol):
    """What the run driver needs of a search strategy (tmaze_evolver.run)."""

    generation: int
    best_genome: np.ndarray | None
    best_fitness: float | None
    best_generation: int | None

    def ask(self) -> np.ndarray:
        """The genomes to evaluate now, (population, genome length); asking again before tell()
        returns the same ones."""
        ...

    def tell(self, fitness: np.ndarray) -> None:
        """One fitness per genome of the last ask(), higher better; the next generation."""
        ...

    def state_dict(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """(arrays for .npz, JSON-serialisable meta): everything a resume needs."""
        ...


@dataclass(frozen=True, eq=False)
class SearchSetup:
    """What a strategy is built for, whatever its settings: the population it asks at a time,
    its seed (all its randomness), the genome it starts from (None: its own random start) and
    the genome's length."""

    population: int
    seed: int
    start: np.ndarray | None = None
    genome_length: int = GENOME_LENGTH


@dataclass(frozen=True)
class StrategyEntry:
    """One registered strategy: where its class lives and what provides its library.

    The class has the classmethods create(settings, setup) and restore(settings, setup, arrays,
    meta), settings a mapping of its `Settings`, setup a `SearchSetup`; `Settings` is a frozen
    dataclass of floats, ints and bools (the GA's is GAConfig, less population and length)."""

    module: str
    cls: str
    summary: str
    requires: str | None = None  # the importable library
    extra: str | None = None  # pip extra that installs it

    def load(self, *, to_run: bool = True) -> Any:
        """The strategy's class (its module imports its library only when it runs); to run
        it, a UserError naming the extra where the library is missing."""
        if to_run and self.requires is not None and importlib.util.find_spec(self.requires) is None:
            raise UserError(
                f"this strategy needs {self.requires}, an optional extra: pip install "
                f"'.[{self.extra}]'"
            )
        return getattr(importlib.import_module(self.module), self.cls)


DEFAULT_STRATEGY = "ga"

STRATEGIES: dict[str, StrategyEntry] = {
    "ga": StrategyEntry(
        "tmaze_evolver.ga",
        "GeneticAlgorithm",
        "the paper's generational GA: elitism, linear ranking, two-point crossover, eq. 2",
    ),
    "sep-cma": StrategyEntry(
        "tmaze_evolver.sep_cma",
        "SepCMA",
        "separable (diagonal) CMA-ES from pycma",
        requires="cma",
        extra="cma",
    ),
    "snes": StrategyEntry(
        "tmaze_evolver.evosax_es",
        "SNES",
        "separable natural evolution strategy (rank-shaped) from evosax",
        requires="evosax",
        extra="es",
    ),
    "open-es": StrategyEntry(
        "tmaze_evolver.evosax_es",
        "OpenES",
        "OpenAI-ES with centred ranks and mirrored sampling from evosax",
        requires="evosax",
        extra="es",
    ),
}


def strategy_entry(name: str) -> StrategyEntry:
    """The registry's entry; a UserError listing the strategies for an unknown name."""
    try:
        return STRATEGIES[name]
    except KeyError:
        raise UserError(
            f"no strategy {name!r}; the strategies are {', '.join(STRATEGIES)}"
        ) from None


def settings_class(name: str) -> Any:
    """The settings dataclass of a strategy."""
    return strategy_entry(name).load(to_run=False).Settings


def strategy_settings(name: str, given: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """All settings of a non-GA strategy, defaults filled in, checked by its dataclass; a
    UserError naming the valid keys for an unknown one."""
    cls = settings_class(name)
    known = {f.name: f for f in fields(cls)}
    unknown = sorted(set(given or {}) - set(known))
    if unknown:
        raise UserError(
            f"strategy {name} has no setting {', '.join(unknown)}; its settings are "
            f"{', '.join(known)}"
        )
    return asdict(cls(**dict(given or {})))


def make_strategy(name: str, settings: Mapping[str, Any], setup: SearchSetup) -> Strategy:
    """A fresh strategy (the GA's settings: GAConfig's fields)."""
    built: Strategy = strategy_entry(name).load().create(settings, setup)
    return built


def restore_strategy(
    name: str,
    settings: Mapping[str, Any],
    setup: SearchSetup,
    arrays: Mapping[str, np.ndarray],
    meta: Mapping[str, Any],
) -> Strategy:
    """The strategy a checkpoint's state_dict() describes, continuing exactly where it was."""
    restored: Strategy = strategy_entry(name).load().restore(settings, setup, arrays, meta)
    return restored


class ReplayedStrategy(ABC):
    """A library's strategy, checkpointed as the fitness it was told (see the module doc).

    Subclasses build the library's object (`_build`), draw a generation (`_sample`) and update
    it (`_update`); this class keeps the best genome, the asked population and the history."""

    Settings: Any  # the dataclass of the subclass's settings

    def __init__(self, settings: Any, setup: SearchSetup) -> None:
        if setup.population < 2:
            raise UserError(f"population must be >= 2, got {setup.population}")
        if setup.seed < 0:
            raise UserError(f"seed must be >= 0, got {setup.seed}")
        length = setup.genome_length
        mean = np.zeros(length) if setup.start is None else np.asarray(setup.start, np.float64)
        if mean.shape != (length,):
            raise UserError(f"the start genome needs {length} genes, got {mean.shape}")
        self.settings = settings
        self.population = setup.population
        self.genome_length = length
        self.generation = 0
        self.best_genome: np.ndarray | None = None
        self.best_fitness: float | None = None
        self.best_generation: int | None = None
        self._history: list[np.ndarray] = []
        self._asked: np.ndarray | None = None
        self._build(mean, setup.seed)

    @abstractmethod
    def _build(self, mean: np.ndarray, seed: int) -> None:
        """Create the library's object around `mean`, all its randomness from `seed`."""

    @abstractmethod
    def _sample(self) -> np.ndarray:
        """The library's next population, (population, genome_length)."""

    @abstractmethod
    def _update(self, genomes: np.ndarray, fitness: np.ndarray) -> None:
        """Tell the library the fitness (higher better) of the genomes it gave."""

    @staticmethod
    @abstractmethod
    def library_version() -> str:
        """The library's version: a resume under another could replay differently."""

    def ask(self) -> np.ndarray:
        if self._asked is None:
            self._asked = np.asarray(self._sample(), np.float64)
        return self._asked.copy()

    def tell(self, fitness: np.ndarray) -> None:
        fitness = np.asarray(fitness, dtype=np.float64)
        if fitness.shape != (self.population,):
            raise ValueError(f"expected {self.population} fitness values, got {fitness.shape}")
        if not np.all(np.isfinite(fitness)):
            raise ValueError("fitness values must be finite")
        genomes = self.ask()
        best = int(np.argmax(fitness))
        if self.best_fitness is None or fitness[best] > self.best_fitness:
            self.best_fitness = float(fitness[best])
            self.best_genome = genomes[best].copy()
            self.best_generation = self.generation
        self._update(genomes, fitness)
        self._history.append(fitness.copy())
        self._asked = None
        self.generation += 1

    def state_dict(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        history = np.array(self._history).reshape(len(self._history), self.population)
        meta = {
            "generation": self.generation,
            "best_fitness": self.best_fitness,
            "best_generation": self.best_generation,
            "library_version": self.library_version(),
        }
        return {"fitness_history": history}, meta

    @classmethod
    def create(cls, settings: Mapping[str, Any], setup: SearchSetup) -> ReplayedStrategy:
        """A fresh strategy from its settings' mapping."""
        return cls(cls.Settings(**settings), setup)

    @classmethod
    def restore(
        cls,
        settings: Mapping[str, Any],
        setup: SearchSetup,
        arrays: Mapping[str, np.ndarray],
        meta: Mapping[str, Any],
    ) -> ReplayedStrategy:
        """Rebuild from the seed and replay the history; ValueError where the checkpoint is not
        this strategy's (another library version, a history of the wrong shape, or a best that
        the replay does not reach)."""
        if meta["library_version"] != cls.library_version():
            raise ValueError(
                f"checkpoint written with {cls.__name__}'s library {meta['library_version']}, "
                f"this is {cls.library_version()}: its replay could differ"
            )
        history = np.asarray(arrays["fitness_history"], np.float64)
        if history.ndim != 2 or history.shape[1:] != (setup.population,):
            raise ValueError(f"fitness history of shape {history.shape}")
        if history.shape[0] != int(meta["generation"]):
            raise ValueError(f"{history.shape[0]} generations of history, {meta['generation']}")
        strategy = cls.create(settings, setup)
        for fitness in history:
            strategy.tell(fitness)
        if strategy.best_fitness != meta["best_fitness"]:
            raise ValueError(
                f"replay reached best {strategy.best_fitness}, checkpoint {meta['best_fitness']}"
            )
        return strategy
