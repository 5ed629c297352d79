"""Evolution curves (paper Fig. evolved trend): best-so-far fitness and its steps per generation,
mean over runs with a 70 % band.

The band is the t-based 70 % confidence interval of the mean over runs (mean +- t * sem), the
reading of the paper's "70 % confidence level"; a generation with fewer than two runs has none
(NaN). Runs of different length are aligned on the generation column; each generation averages
the runs that reached it.

Steps of the best-so-far agent: `generations.csv` gives the mean steps of each generation's best
genome (`mean_steps_best`); the best-so-far agent's steps are those of the generation in which
the best-so-far fitness was last raised, carried forward until it is raised again.

Best-so-far is the maximum of many noisy few-trial means and overstates the agent; beside it each
run's chosen agent is shown with its fitness on fresh validation seeds (tmaze_evolver.validation).
The curves are comparable with the paper's only for runs with its budget (PAPER_BUDGET).
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from tmaze_evolver.checkpoint import read_json
from tmaze_evolver.config import PRESETS, migrate_config, override_value
from tmaze_evolver.run_directory import CONFIG_NAME
from tmaze_evolver.run_directory import CSV_COLUMNS as COLUMNS
from tmaze_evolver.validation import read_validation
from tmaze_sim.errors import UserError

BAND_LEVEL = 0.70
BUDGET_KEYS = ("generations", "population", "trials", "max_steps")
PAPER_BUDGET = {k: override_value(PRESETS["paper"], k) for k in BUDGET_KEYS}


def read_generations(run_dir: Path) -> dict[str, np.ndarray]:
    """The columns of a run's generations.csv as float arrays."""
    with (Path(run_dir) / "generations.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    missing = set(COLUMNS) - set(rows[0] if rows else ())
    if missing:
        raise UserError(f"{run_dir}/generations.csv lacks columns {sorted(missing)}")
    return {c: np.array([float(r[c]) for r in rows]) for c in COLUMNS}


def best_so_far_steps(best_so_far: np.ndarray, steps_best: np.ndarray) -> np.ndarray:
    """Steps of the best-so-far agent: taken where best-so-far rises, carried forward."""
    raised = np.r_[True, np.diff(best_so_far) > 0]
    return steps_best[np.maximum.accumulate(np.where(raised, np.arange(len(raised)), 0))]


def aligned(runs: Sequence[dict[str, np.ndarray]], values: Sequence[np.ndarray]) -> np.ndarray:
    """(runs, generations) array of per-run values placed by generation, NaN where absent."""
    gens = [r["generation"].astype(np.int64) for r in runs]
    out = np.full((len(runs), max(int(g.max()) for g in gens) + 1), np.nan)
    for i, (g, v) in enumerate(zip(gens, values, strict=True)):
        out[i, g] = v
    return out


def t_band(values: np.ndarray, level: float = BAND_LEVEL) -> dict[str, list[float]]:
    """Per column: mean over rows (NaN ignored), t-based CI bounds and the number of rows."""
    n = np.sum(~np.isnan(values), axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.nansum(values, axis=0) / n
        sd = np.sqrt(np.nansum((values - mean) ** 2, axis=0) / (n - 1))
        half = stats.t.ppf((1 + level) / 2, np.maximum(n - 1, 1)) * sd / np.sqrt(n)
    half = np.where(n >= 2, half, np.nan)
    return {
        "mean": mean.tolist(),
        "lo": (mean - half).tolist(),
        "hi": (mean + half).tolist(),
        "n": n.tolist(),
    }


def run_budget(run_dir: Path) -> dict[str, int] | None:
    """Generations, population, trials and max_steps of a run (its config.json), if recorded."""
    path = Path(run_dir) / CONFIG_NAME
    if not path.is_file():
        return None
    config = migrate_config(read_json(path))  # any version's config.json
    budget = {k: override_value(config, k) for k in BUDGET_KEYS}
    return {k: int(v) for k, v in budget.items() if v is not None}


def chosen_agent(run_dir: Path) -> dict[str, Any] | None:
    """The run's validated agent: generation, training and validation fitness, or None."""
    record = read_validation(run_dir)
    if record is None:
        return None
    chosen = record["candidates"][record["chosen"]]
    return {**chosen, "validation_trials": len(record["seeds"])}


def evolution_curves(run_dirs: Sequence[Path], level: float = BAND_LEVEL) -> dict[str, Any]:
    """Mean best-so-far fitness and steps per generation over runs, with bands and final values,
    each run's validated agent, and whether the runs had the paper's budget."""
    if not run_dirs:
        raise UserError("no run directories")
    runs = [read_generations(d) for d in run_dirs]
    budgets = [run_budget(d) for d in run_dirs]
    agents = [chosen_agent(d) for d in run_dirs]
    validated = [a["validation_fitness_mean"] for a in agents if a is not None]
    fitness = aligned(runs, [r["best_so_far"] for r in runs])
    steps = aligned(runs, [best_so_far_steps(r["best_so_far"], r["mean_steps_best"]) for r in runs])
    fit_band, step_band = t_band(fitness, level), t_band(steps, level)
    return {
        "generation": list(range(fitness.shape[1])),
        "fitness": fit_band,
        "steps": step_band,
        "band_level": level,
        "n_runs": len(runs),
        "final_fitness": fit_band["mean"][-1],
        "final_steps": step_band["mean"][-1],
        "runs": [str(d) for d in run_dirs],
        "budgets": budgets,
        "paper_budget": all(b == PAPER_BUDGET for b in budgets),
        "agents": agents,
        "agent_validation_fitness": float(np.mean(validated)) if validated else None,
    }
