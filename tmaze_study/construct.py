"""Make the hand-wired memory network (tmaze_controller.circuit) into a bundled run: choose its
drive settings on tuning seeds, validate the choice on fresh ones, write the run directory.

    run_dir = construct(Path("config/agents/trained/run_0"))   # what `tmaze construct` does

The circuit's logic is fixed; what the simulator has to decide is how hard it steers and turns.
Each cell of the grid (`DEFAULT_GRID`: steer x turn) is one genome scored on `tuning_trials`
seeds of a stream of its own; every cell is written to `cells/` as it finishes, so a killed
search resumes where it stopped and gives the same choice. The choice is the cell whose own
mean and its grid neighbours' is highest (a setting that works where small changes work too),
then its own mean. Its agent is then scored on `validation_trials` seeds of another stream.

The run directory holds what an evolved run holds where it has a meaning (docs/design.md §15):
agent_genome.json, config.json (the method, the circuit's settings, the unit names, the task
and every seed), construction.csv (the grid, in place of generations.csv), validation.json and
provenance.json.
"""

from __future__ import annotations

import csv
import io
import itertools
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from tmaze_controller.circuit import CircuitSpec, build_circuit, circuit_spec_from_dict
from tmaze_controller.genome import save_genome
from tmaze_evolver.checkpoint import atomic_write_bytes, json_bytes, read_json
from tmaze_evolver.provenance import provenance
from tmaze_sim.errors import UserError
from tmaze_sim.task_config import TIMEOUT_STEPS, TaskConfig

METHOD = "construction"
DEFAULT_SPEC, PAPER_TASK = CircuitSpec(), TaskConfig()
DEFAULT_GRID: dict[str, tuple[float, ...]] = {
    "steer": (50.0, 60.0, 70.0, 80.0),
    "turn": (3.0, 3.5, 4.5),
}
# Seed streams of their own, apart from the GA's (run seeds), its validation and the demo's
# small seeds (s x 1000 + i).
TUNING_STREAM, VALIDATION_STREAM = 0x636F6E, 0x76636F  # "con", "vco"

if TYPE_CHECKING:  # the evaluator compiles kernels; `tmaze --help` and the study's checks don't
    from tmaze_evolver.fast import FastEvaluator


def stream_seeds(stream: int, seed: int, n: int) -> np.ndarray:
    """(n,) int64 trial seeds of one stream."""
    sequence = np.random.SeedSequence([seed], spawn_key=(stream,))
    return sequence.generate_state(n, dtype=np.uint32).astype(np.int64)


def grid_cells(grid: Mapping[str, Sequence[float]]) -> list[dict[str, float]]:
    """Every combination of the grid's values, in the grid's order (the last name fastest)."""
    names = list(grid)
    return [dict(zip(names, values, strict=True)) for values in itertools.product(*grid.values())]


def cell_name(cell: Mapping[str, float]) -> str:
    return "_".join(f"{k}{v:g}" for k, v in cell.items())


def robust_choice(grid: Mapping[str, Sequence[float]], means: Mapping[str, float]) -> str:
    """The cell (by name) of highest mean over itself and its grid neighbours (one step along
    one axis), then of highest own mean, then the first."""
    axes = [list(v) for v in grid.values()]
    names = list(grid)

    def neighbourhood(index: tuple[int, ...]) -> float:
        around = [index]
        for axis in range(len(axes)):
            for step in (-1, 1):
                moved = list(index)
                moved[axis] += step
                if 0 <= moved[axis] < len(axes[axis]):
                    around.append(tuple(moved))
        return float(np.mean([means[name_at(i)] for i in around]))

    def name_at(index: tuple[int, ...]) -> str:
        return cell_name({n: axes[a][i] for a, (n, i) in enumerate(zip(names, index, strict=True))})

    indices = list(itertools.product(*(range(len(a)) for a in axes)))
    # max keeps the first of equal keys: the grid's order breaks the last ties
    return name_at(max(indices, key=lambda i: (neighbourhood(i), means[name_at(i)])))


def spec_for(base: CircuitSpec, cell: Mapping[str, float]) -> CircuitSpec:
    """The base settings with a grid cell's values."""
    return circuit_spec_from_dict({**base.to_dict(), **cell})


def score_cells(
    evaluator: FastEvaluator, specs: Sequence[CircuitSpec], seeds: np.ndarray, max_steps: int
) -> list[dict[str, Any]]:
    """Each cell's genome on the seeds, all in one evaluation (one lane per core: a trial does
    not depend on what shares its batch): its settings, per-trial fitness and steps, means."""
    genomes = np.stack([build_circuit(spec).genome for spec in specs])
    result = evaluator.evaluate(genomes, seeds, max_steps)
    return [
        {
            "spec": spec.to_dict(),
            "fitness": [float(f) for f in result.fitness[k]],
            "steps": [int(s) for s in result.steps[k]],
            "mean_fitness": float(np.mean(result.fitness[k])),
            "mean_steps": float(np.mean(result.steps[k])),
        }
        for k, spec in enumerate(specs)
    ]


def construct(
    out: Path,
    grid: Mapping[str, Sequence[float]] = DEFAULT_GRID,
    base: CircuitSpec = DEFAULT_SPEC,
    tuning_trials: int = 40,
    validation_trials: int = 20,
    max_steps: int = TIMEOUT_STEPS,
    seed: int = 0,
    task: TaskConfig = PAPER_TASK,
    progress: bool = True,
    command: str = "tmaze construct",
) -> Path:
    """Search the grid into `out`/cells (resuming what is there), then write the run directory
    `out` (module docstring) and return it."""
    from tqdm import tqdm

    from tmaze_evolver.fast import FastEvaluator

    unknown = sorted(set(grid) - set(CircuitSpec.__dataclass_fields__))
    if unknown or not grid or not all(grid.values()):
        raise UserError(f"the grid needs values for CircuitSpec fields, got {dict(grid)}")
    if tuning_trials < 1 or validation_trials < 1 or max_steps < 1:
        raise UserError("tuning and validation trials and max_steps must be at least 1")
    out = Path(out)
    cells_dir = out / "cells"
    cells_dir.mkdir(parents=True, exist_ok=True)
    settings = {
        "grid": {k: list(v) for k, v in grid.items()},
        "base": base.to_dict(),
        "tuning_trials": tuning_trials,
        "max_steps": max_steps,
        "seed": seed,
        "task": task.to_dict(),
    }
    search_file = cells_dir / "search.json"
    if search_file.is_file() and read_json(search_file) != settings:
        raise UserError(
            f"{cells_dir} holds a search with other settings; remove it or choose another --out"
        )
    atomic_write_bytes(search_file, json_bytes(settings))

    tuning = stream_seeds(TUNING_STREAM, seed, tuning_trials)
    evaluator = FastEvaluator(task=task)
    started = time.time()
    cells = grid_cells(grid)
    todo = [c for c in cells if not (cells_dir / f"{cell_name(c)}.json").is_file()]
    with tqdm(
        total=len(cells), initial=len(cells) - len(todo), desc="construct: grid", unit="cell",
        disable=not progress,
    ) as bar:  # fmt: skip
        for start in range(0, len(todo), evaluator.lanes):  # as many cells at once as lanes
            chunk = todo[start : start + evaluator.lanes]
            specs = [spec_for(base, cell) for cell in chunk]
            records = score_cells(evaluator, specs, tuning, max_steps)
            for cell, record in zip(chunk, records, strict=True):
                atomic_write_bytes(cells_dir / f"{cell_name(cell)}.json", json_bytes(record))
                bar.update(1)
    scored = {cell_name(c): read_json(cells_dir / f"{cell_name(c)}.json") for c in cells}
    chosen = robust_choice(grid, {n: r["mean_fitness"] for n, r in scored.items()})
    spec = spec_for(base, {k: scored[chosen]["spec"][k] for k in grid})

    validation = stream_seeds(VALIDATION_STREAM, seed, validation_trials)
    [checked] = score_cells(evaluator, [spec], validation, max_steps)
    circuit = build_circuit(spec)
    save_genome(out / "agent_genome.json", circuit.genome)
    write_construction_csv(out / "construction.csv", grid, scored, chosen)
    atomic_write_bytes(
        out / "config.json",
        json_bytes(
            {
                "method": METHOD,
                "circuit": spec.to_dict(),
                "units": circuit.names,
                "chosen_cell": chosen,
                **settings,
                "tuning_seeds": [int(s) for s in tuning],
                "validation_seeds": [int(s) for s in validation],
            }
        ),
    )
    atomic_write_bytes(
        out / "validation.json",
        json_bytes(
            {
                "seeds": [int(s) for s in validation],
                "max_steps": max_steps,
                "fitness": checked["fitness"],
                "steps": checked["steps"],
                "validation_fitness_mean": checked["mean_fitness"],
                "tuning_fitness_mean": scored[chosen]["mean_fitness"],
            }
        ),
    )
    numerics = provenance()
    atomic_write_bytes(
        out / "provenance.json",
        json_bytes(
            {
                "command": command,
                "commit": numerics["commit"],
                "machine": f"{numerics['cpu']}, {numerics['cores']} cores, {numerics['platform']}",
                "wall_time_s": round(time.time() - started, 3),
                "numerics": numerics,
            }
        ),
    )
    return out


def write_construction_csv(
    path: Path,
    grid: Mapping[str, Sequence[float]],
    scored: Mapping[str, Mapping[str, Any]],
    chosen: str,
) -> None:
    """One row per grid cell: its settings, mean and sd of fitness, mean steps, chosen or not."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow([*grid, "mean_fitness", "sd_fitness", "mean_steps", "chosen"])
    for name, record in scored.items():
        writer.writerow(
            [
                *(record["spec"][k] for k in grid),
                repr(record["mean_fitness"]),
                repr(sample_sd(record["fitness"])),
                repr(record["mean_steps"]),
                int(name == chosen),
            ]
        )
    atomic_write_bytes(path, buffer.getvalue().encode())


def sample_sd(values: Sequence[float]) -> float:
    """The sample standard deviation (0 for fewer than two values)."""
    return float(np.std(values, ddof=1)) if len(values) > 1 else 0.0


def is_constructed(run_dir: Path) -> bool:
    """Whether a bundled run was made by `construct` (it has no generations.csv)."""
    path = Path(run_dir) / "config.json"
    if not path.is_file():
        return False
    stored = read_json(path)
    return isinstance(stored, dict) and stored.get("method") == METHOD
