"""Natural-gradient evolution strategies from evosax (JAX), behind the strategy seam.

    tmaze evolve --strategy snes --strategy-set sigma0=0.05 --init-from config/agents/paper/run_0

- `SNES` (Schaul et al. 2011): a diagonal Gaussian whose mean and per-gene step follow the
  natural gradient of rank-shaped fitness (evosax's utility weights); its step-size learning
  rate is evosax's default for the dimension.
- `OpenES` (Salimans et al. 2017): a fixed isotropic step, mirrored (antithetic) sampling,
  centred-rank fitness and an Adam step on the mean.

Both run in 64-bit JAX, so genomes are the float64 the rest of the project uses. All
randomness comes from JAX keys folded from the seed and the generation, so a generation's
sample depends on nothing but the state the replay rebuilds. evosax minimises: it is told the
negated fitness.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np

from tmaze_evolver.strategy import ReplayedStrategy
from tmaze_sim.errors import UserError

_EVOSAX_SPAWN_KEY = 0x6573  # "es": folded into each seed's key


@dataclass(frozen=True)
class SNESSettings:
    """sigma0: each gene's initial step (0.3 samples the GA's random first population around
    zero; a few hundredths keep a start genome's behaviour); learning_rate: the mean's."""

    sigma0: float = 0.3
    learning_rate: float = 1.0

    def __post_init__(self) -> None:
        if not (self.sigma0 > 0.0 and self.learning_rate > 0.0):
            raise UserError("sigma0 and learning_rate must be > 0")


@dataclass(frozen=True)
class OpenESSettings:
    """sigma: the fixed step of every gene; learning_rate: Adam's, on the mean."""

    sigma: float = 0.05
    learning_rate: float = 0.01

    def __post_init__(self) -> None:
        if not (self.sigma > 0.0 and self.learning_rate > 0.0):
            raise UserError("sigma and learning_rate must be > 0")


class _EvosaxStrategy(ReplayedStrategy):
    """The seam around one evosax algorithm: its object, params and state, keys per generation."""

    def _build(self, mean: np.ndarray, seed: int) -> None:
        import jax

        jax.config.update("jax_enable_x64", True)
        import jax.numpy as jnp

        # One evosax object per shape and settings: its jitted ask and tell are compiled once
        # per process (a static argument), not again by every replay or run.
        self._es, self._params = _shared(
            type(self), self.population, self.genome_length, self.settings
        )
        self._key = jax.random.fold_in(jax.random.key(seed), _EVOSAX_SPAWN_KEY)
        self._state = self._es.init(self._key, jnp.asarray(mean), self._params)

    @classmethod
    def _algorithm(cls, population: int, solution: Any, settings: Any) -> tuple[Any, Any]:
        """(the evosax object, its params) for a solution shaped like `solution`."""
        raise NotImplementedError

    def _keys(self) -> tuple[Any, Any]:
        import jax

        ask_key, tell_key = jax.random.split(jax.random.fold_in(self._key, self.generation))
        return ask_key, tell_key

    def _sample(self) -> np.ndarray:
        population, self._state = self._es.ask(self._keys()[0], self._state, self._params)
        return np.asarray(population, np.float64)

    def _update(self, genomes: np.ndarray, fitness: np.ndarray) -> None:
        import jax.numpy as jnp

        self._state, _ = self._es.tell(
            self._keys()[1], jnp.asarray(genomes), jnp.asarray(-fitness), self._state, self._params
        )

    @staticmethod
    def library_version() -> str:
        from importlib.metadata import version

        return f"evosax {version('evosax')}, jax {version('jax')}"


@functools.cache
def _shared(
    cls: type[_EvosaxStrategy], population: int, genome_length: int, settings: Any
) -> tuple[Any, Any]:
    import jax.numpy as jnp

    return cls._algorithm(population, jnp.zeros(genome_length), settings)


class SNES(_EvosaxStrategy):
    """evosax's SNES (see the module doc)."""

    Settings = SNESSettings

    @classmethod
    def _algorithm(cls, population: int, solution: Any, settings: Any) -> tuple[Any, Any]:
        import optax
        from evosax import algorithms

        es = algorithms.SNES(population, solution, optimizer=optax.sgd(settings.learning_rate))
        return es, es.default_params.replace(std_init=settings.sigma0)


class OpenES(_EvosaxStrategy):
    """evosax's Open_ES (see the module doc); the population must be even (mirrored pairs)."""

    Settings = OpenESSettings

    @classmethod
    def _algorithm(cls, population: int, solution: Any, settings: Any) -> tuple[Any, Any]:
        import optax
        from evosax.algorithms import Open_ES

        if population % 2:
            raise UserError(f"open-es samples mirrored pairs: population {population} is odd")
        es = Open_ES(
            population,
            solution,
            optimizer=optax.adam(settings.learning_rate),
            std_schedule=optax.constant_schedule(settings.sigma),
        )
        return es, es.default_params
