"""`tmaze sweep`: what memory is worth across the task's free choices (docs/design.md §5.2).

A sweep is a grid of task knob values (`tmaze_sim.task_config.TaskConfig` fields) x seeds, on a
base task that sets the knobs outside the grid (`--set`; by default the paper task's). Per cell,
on the trial seeds ``seed * 1000 + i`` (the demo's) and the preset's trial timeout:

- ``perfect``: the oracle with perfect memory; ``memoryless``: the oracle choosing a uniform arm
  every lap; ``blind``: the blind robot at its best constant speed (`tmaze_analysis.reactive`);
  each with its mean fitness, bootstrap 95 % interval, steps and reflex fraction;
- ``memory_worth``: perfect less the better of blind and memoryless, what memory is worth over
  the best strategy without it;
- with ``evolve``: an evolution at the preset's budget in the cell's task, its validated agent on
  the same trial seeds, its state-reset twin and the paired memory test.

Each cell is written to OUT/cells/<name>.json as it finishes (atomically); a rerun skips the
cells that are there, so a killed sweep resumes where it stopped and ends with the same table.
OUT/sweep.json holds the sweep's definition (a rerun must match it); OUT/table.csv,
OUT/table.json, OUT/table.md and OUT/memory_worth.png are written from the cells at the end.
"""

from __future__ import annotations

import csv
import itertools
import json
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from tmaze_analysis.baselines import (
    UNIFORM,
    memoryless_arms,
    outcomes_behaviour,
    perfect_memory_arms,
    run_oracle,
)
from tmaze_analysis.memory import paired_memory_test
from tmaze_analysis.reactive import agent_twins, blind_drive
from tmaze_evolver.checkpoint import atomic_write_bytes, json_bytes, read_json
from tmaze_evolver.config import PRESETS, EvolutionConfig
from tmaze_sim.errors import UserError
from tmaze_sim.oracle import max_laps
from tmaze_sim.task_config import KNOBS, TaskConfig, knob_value, task_config_from_dict
from tmaze_study.demo import demo_trial_seeds

TABLE_COLUMNS = (
    "cell",
    "seed",
    "knobs",
    "perfect",
    "memoryless",
    "blind",
    "blind_speed",
    "memory_worth",
    "perfect_reflex_fraction",
    "agent",
    "state_reset",
    "p_paired",
)


@dataclass(frozen=True)
class Sweep:
    """A grid of knob values (each a list) x seeds, at a preset's budget, on a base task (the
    knobs outside the grid; `--set`)."""

    grid: dict[str, list[Any]]
    seeds: tuple[int, ...] = (0,)
    trials: int = 20
    preset: str = "quick"
    evolve: bool = False
    task: TaskConfig = field(default_factory=TaskConfig)

    def __post_init__(self) -> None:
        for name, values in self.grid.items():
            if name not in KNOBS:
                raise UserError(
                    f"--grid {name}: no such task knob; the knobs are {', '.join(KNOBS)}"
                )
            if not values:
                raise UserError(f"--grid {name}: no values")
            if name in self.task.changed():
                raise UserError(f"--grid {name}: set by --set too; give it in one of them")
        if not self.seeds or min(self.seeds) < 0:
            raise UserError(f"--seeds must be >= 0, got {list(self.seeds)}")
        if not 2 <= self.trials <= 1000:  # each control's 95 % interval needs two trials
            raise UserError(f"--trials must be between 2 and 1000, got {self.trials}")
        if self.preset not in PRESETS:
            raise UserError(f"--preset must be one of {', '.join(PRESETS)}, got {self.preset}")
        self.tasks()  # every cell's task is checked before any cell runs

    @property
    def evolution(self) -> EvolutionConfig:
        return PRESETS[self.preset]

    def tasks(self) -> list[TaskConfig]:
        """The grid's tasks, in row-major order of the grid's names."""
        names = list(self.grid)
        return [
            replace(self.task, **dict(zip(names, values, strict=True)))
            for values in itertools.product(*(self.grid[n] for n in names))
        ]

    def cells(self) -> list[tuple[str, TaskConfig, int]]:
        """(name, task, seed) of every cell."""
        out = []
        for task in self.tasks():
            knobs = {n: getattr(task, n) for n in self.grid}
            for seed in self.seeds:
                name = "_".join(f"{n}={v}" for n, v in knobs.items()) + f"_seed={seed}"
                out.append((name, task, seed))
        return out

    def to_dict(self) -> dict[str, Any]:
        return {
            "grid": self.grid,
            "seeds": list(self.seeds),
            "trials": self.trials,
            "preset": self.preset,
            "evolve": self.evolve,
            "task": self.task.to_dict(),
        }


def parse_grid(items: Sequence[str]) -> dict[str, list[Any]]:
    """``--grid name=v1,v2`` options -> {name: [values]}, each value of the knob's type."""
    grid: dict[str, list[Any]] = {}
    for item in items:
        name, sep, values = item.partition("=")
        if not sep or not values:
            raise UserError(f"--grid {item!r}: expected NAME=V1,V2,...")
        if name in grid:
            raise UserError(f"--grid {name} given twice")
        grid[name] = [knob_value("--grid", name, v) for v in values.split(",")]
    return grid


def summary(outcomes: Sequence[Any]) -> dict[str, Any]:
    """Fitness mean and interval, steps and reflex fraction of a control's trials."""
    b = outcomes_behaviour(outcomes)
    return {
        k: b[k] for k in ("fitness_mean", "fitness_ci95", "fitness_sd", "steps_mean", "n_trials")
    } | {"reflex_active_fraction": b["reflex_active_fraction_mean"]}


def run_cell(task: TaskConfig, seed: int, sweep: Sweep, out: Path) -> dict[str, Any]:
    """One cell's controls (and, with evolve, its agent): see the module docstring."""
    steps = sweep.evolution.max_steps
    seeds = demo_trial_seeds(seed, sweep.trials)
    oracle = run_oracle(
        {
            "perfect": [perfect_memory_arms(int(s)) for s in seeds],
            "memoryless": [memoryless_arms(int(s), UNIFORM, max_laps(steps)) for s in seeds],
        },
        seeds,
        steps,
        task=task,
    )
    speed, tuning, blind = blind_drive(seeds, steps, task=task)
    cell: dict[str, Any] = {
        "task": task.to_dict(),
        "seed": seed,
        "trial_seeds": [int(s) for s in seeds],
        "max_steps": steps,
        "perfect": summary(oracle["perfect"]),
        "memoryless": summary(oracle["memoryless"]),
        "blind": {**summary(blind.outcomes), "speed": speed, "tuning_fitness": tuning},
    }
    cell["memory_worth"] = cell["perfect"]["fitness_mean"] - max(
        cell["blind"]["fitness_mean"], cell["memoryless"]["fitness_mean"]
    )
    if sweep.evolve:
        cell["evolved"] = evolve_cell(task, seed, sweep, out, seeds)
    return cell


def evolve_cell(
    task: TaskConfig, seed: int, sweep: Sweep, out: Path, seeds: np.ndarray
) -> dict[str, Any]:
    """An evolution at the preset's budget in this task (resumable from its checkpoints), its
    validated agent against its state-reset twin on the cell's trial seeds."""
    from tmaze_controller.genome import load_genome
    from tmaze_evolver.fast import FastEvaluator
    from tmaze_evolver.run import agent_genome_file, run_evolution

    config = replace(sweep.evolution, runs=1, seed=seed, task=task)
    run_dir = out / "evolution"
    summaries = run_evolution(
        config, run_dir, FastEvaluator(task=task), resume=True, progress=False
    )
    if not (summaries and summaries[0].completed):
        # stopped at a checkpoint by a signal: the cell is not done, a rerun resumes it
        raise KeyboardInterrupt
    genome = load_genome(agent_genome_file(run_dir / "run_0"))
    pair = agent_twins({"agent": genome}, seeds, config.max_steps, task=task)["agent"]
    intact, reset = pair["intact"].outcomes, pair["state_reset"].outcomes
    return {
        "agent": summary(intact),
        "state_reset": summary(reset),
        "paired": paired_memory_test(
            [o.reward_sequence for o in intact],
            [o.reward_sequence for o in reset],
            [o.fitness for o in intact],
            [o.fitness for o in reset],
        ),
    }


def run_sweep(sweep: Sweep, out: str | Path, progress: bool = True) -> list[dict[str, Any]]:
    """Every cell not yet done, then the table and figure; returns the table's rows."""
    out = Path(out)
    definition = out / "sweep.json"
    if definition.is_file():
        theirs = read_json(definition)
        if isinstance(theirs, dict):  # one from before the base task was recorded: the default
            theirs["task"] = task_config_from_dict(theirs.get("task")).to_dict()
        if theirs != json.loads(json.dumps(sweep.to_dict())):
            raise UserError(f"{out} holds a different sweep; choose another --out or the same grid")
    else:
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(definition, json_bytes(sweep.to_dict()))
    (out / "cells").mkdir(exist_ok=True)
    cells = sweep.cells()
    with tqdm(total=len(cells), desc="sweep", unit="cell", disable=not progress) as bar:
        for name, task, seed in cells:
            path = out / "cells" / f"{name}.json"
            if not path.is_file():
                bar.set_postfix_str(name)
                started = time.perf_counter()
                cell = run_cell(task, seed, sweep, out / "cells" / name)
                cell["seconds"] = round(time.perf_counter() - started, 1)
                atomic_write_bytes(path, json_bytes(cell))
            bar.update(1)
    rows = table_rows(sweep, out)
    write_table(rows, out)
    return rows


def table_rows(sweep: Sweep, out: Path) -> list[dict[str, Any]]:
    """One row per cell, from the cells' files."""
    rows = []
    for name, task, seed in sweep.cells():
        path = out / "cells" / f"{name}.json"
        try:
            rows.append(_table_row(read_json(path), name, task, seed, sweep))
        except (ValueError, KeyError, TypeError, AttributeError, IndexError) as exc:
            raise UserError(
                f"{path}: not a cell this sweep wrote ({type(exc).__name__}: {exc}); remove it "
                "and rerun to run the cell again"
            ) from None
    return rows


def _table_row(
    cell: dict[str, Any], name: str, task: TaskConfig, seed: int, sweep: Sweep
) -> dict[str, Any]:
    """A cell's row of the table, from its file's content."""
    evolved = cell.get("evolved", {})
    row = {
        "cell": name,
        "seed": seed,
        "knobs": {n: getattr(task, n) for n in sweep.grid},
        "perfect": cell["perfect"]["fitness_mean"],
        "perfect_ci95": cell["perfect"]["fitness_ci95"],
        "memoryless": cell["memoryless"]["fitness_mean"],
        "memoryless_ci95": cell["memoryless"]["fitness_ci95"],
        "blind": cell["blind"]["fitness_mean"],
        "blind_ci95": cell["blind"]["fitness_ci95"],
        "blind_speed": cell["blind"]["speed"],
        "memory_worth": cell["memory_worth"],
        "perfect_reflex_fraction": cell["perfect"]["reflex_active_fraction"],
        "agent": evolved.get("agent", {}).get("fitness_mean"),
        "state_reset": evolved.get("state_reset", {}).get("fitness_mean"),
        "p_paired": evolved.get("paired", {}).get("p_paired"),
    }
    for key in ("perfect", "memoryless", "blind", "blind_speed", "memory_worth"):
        if isinstance(row[key], bool) or not isinstance(row[key], int | float):
            raise TypeError(f"{key} is not a number: {row[key]!r}")
    return row


def write_table(rows: Sequence[Mapping[str, Any]], out: Path) -> None:
    """table.csv (the TABLE_COLUMNS), table.json (every field) and memory_worth.png."""
    atomic_write_bytes(out / "table.json", json_bytes(list(rows)))
    with (out / "table.csv.tmp").open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(TABLE_COLUMNS)
        for r in rows:
            knobs = " ".join(f"{k}={v}" for k, v in r["knobs"].items())
            writer.writerow([knobs if c == "knobs" else _cell_text(r[c]) for c in TABLE_COLUMNS])
    (out / "table.csv.tmp").replace(out / "table.csv")
    atomic_write_bytes(out / "table.md", table_markdown(rows).encode())
    plot_sweep(rows, out / "memory_worth.png")


def table_markdown(rows: Sequence[Mapping[str, Any]]) -> str:
    """The table as markdown: each control's mean fitness with its 95 % interval."""

    def ci(r: Mapping[str, Any], name: str) -> str:
        low, high = r[f"{name}_ci95"]
        return f"{r[name]:.2f} [{low:.2f}, {high:.2f}]"

    knobs = list(rows[0]["knobs"]) if rows else []
    header = [*knobs, "seed", "perfect memory", "memoryless", "blind robot (speed)",
              "memory worth", "oracle's reflex active"]  # fmt: skip
    if any(r["agent"] is not None for r in rows):
        header += ["agent", "state reset", "p (paired)"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for r in rows:
        cells = [str(r["knobs"][k]) for k in knobs] + [
            str(r["seed"]),
            ci(r, "perfect"),
            ci(r, "memoryless"),
            f"{ci(r, 'blind')} ({r['blind_speed']:g} rad/s)",
            f"{r['memory_worth']:.2f}",
            f"{100 * r['perfect_reflex_fraction']:.1f} %",
        ]
        if len(header) > len(cells):
            cells += [
                _cell_text(r["agent"]),
                _cell_text(r["state_reset"]),
                _cell_text(r["p_paired"]),
            ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _cell_text(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4f}"
    return "" if value is None else str(value)


def plot_sweep(rows: Sequence[Mapping[str, Any]], path: Path) -> Path:
    """Per cell: perfect memory, memoryless and the blind robot with their 95 % intervals (and
    the agent where it evolved), one group of bars per cell."""
    import matplotlib.pyplot as plt

    from tmaze_analysis.figures import save

    names = ["perfect", "memoryless", "blind"]
    colours = {"perfect": "#2b8a3e", "memoryless": "#1c7ed6", "blind": "#e8590c"}
    fig, ax = plt.subplots(figsize=(max(6.0, 0.9 * len(rows) + 2), 4.2))
    x = np.arange(len(rows))
    width = 0.26
    for k, name in enumerate(names):
        mean = np.array([r[name] for r in rows], float)
        ci = np.array([r[f"{name}_ci95"] for r in rows], float)
        err = np.abs(ci.T - mean)
        ax.bar(
            x + (k - 1) * width, mean, width, yerr=err, capsize=2, label=name, color=colours[name]
        )
    agents = [(i, r["agent"]) for i, r in enumerate(rows) if r["agent"] is not None]
    if agents:
        ax.scatter(*zip(*agents, strict=True), marker="D", color="black", zorder=3, label="agent")
    ax.set_xticks(x)
    ax.set_xticklabels(
        ["\n".join(f"{v}" for v in r["knobs"].values()) + f"\ns{r['seed']}" for r in rows],
        fontsize=7,
    )
    ax.set_ylabel("fitness (paper eq. 3), mean and 95 % CI")
    ax.set_ylim(0, 5.3)
    ax.axhline(5.0, color="grey", lw=0.5)
    ax.set_title("What memory is worth: " + ", ".join(rows[0]["knobs"]) if rows else "sweep")
    ax.legend(fontsize=8, ncol=4, loc="lower right")
    fig.tight_layout()
    save(fig, path)  # whole or not at all, as every figure
    plt.close(fig)
    return path
