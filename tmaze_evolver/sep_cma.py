"""Separable CMA-ES (Ros and Hansen 2008) from pycma, behind the strategy seam.

    tmaze evolve --strategy sep-cma --strategy-set sigma0=0.05 --init-from config/agents/paper/run_0

pycma's `CMA_diagonal` keeps only the covariance's diagonal, so a generation of 7150 genes costs
O(population x genes), and its learning rates are the ones pycma raises for the diagonal case.
The samples come from a private PCG64 generator passed as pycma's `randn`: pycma otherwise draws
from numpy's global one, which anything in the process may move. Maximising fitness is
minimising its negation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from tmaze_evolver.strategy import ReplayedStrategy
from tmaze_sim.errors import UserError

# Mixed into the sampling generator's seed: apart from the GA's and the trial seeds' streams.
_SEP_CMA_SPAWN_KEY = 0x636D61  # "cma"


@dataclass(frozen=True)
class SepCMASettings:
    """sigma0: the initial step, per gene. 0.3 draws the GA's random first population around
    zero; from a start genome (--init-from) a step of a few hundredths keeps its behaviour."""

    sigma0: float = 0.3

    def __post_init__(self) -> None:
        if not self.sigma0 > 0.0:
            raise UserError(f"sigma0 must be > 0, got {self.sigma0}")


class SepCMA(ReplayedStrategy):
    """pycma's CMAEvolutionStrategy with CMA_diagonal=True (see the module doc)."""

    Settings = SepCMASettings

    def _build(self, mean: np.ndarray, seed: int) -> None:
        import cma

        rng = np.random.Generator(
            np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(_SEP_CMA_SPAWN_KEY,)))
        )

        def randn(*shape: int) -> np.ndarray:
            return rng.standard_normal(shape)

        options: dict[str, Any] = {
            "CMA_diagonal": True,
            "popsize": self.population,
            "randn": randn,
            "seed": np.nan,  # pycma's "do not seed numpy's global generator"
            "verbose": -9,
            "verb_log": 0,
            "verb_disp": 0,
            # a run's length is the configuration's generations, not pycma's stopping rules
            "tolfun": 0,
            "tolfunhist": 0,
            "tolflatfitness": 0,
            "tolx": 0,
            "tolstagnation": np.inf,
        }
        self._es = cma.CMAEvolutionStrategy(mean, self.settings.sigma0, options)

    def _sample(self) -> np.ndarray:
        return np.array(self._es.ask())

    def _update(self, genomes: np.ndarray, fitness: np.ndarray) -> None:
        self._es.tell(list(genomes), list(-fitness))

    @staticmethod
    def library_version() -> str:
        import cma

        return f"cma {cma.__version__}"
