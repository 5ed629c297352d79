"""One run's folder and every file in it, owned by one object (layout: tmaze_evolver.run).

    folder = RunDirectory(Path("out/run_0"), run_config(config, 0))
    folder.begin(RUN_COLUMNS)                    # config.json and the CSV header (checked)
    folder.save_checkpoint(state, arrays)        # each generation: the commit record
    folder.append_row(["0", "1.5", ...])
    folder.save_best(genome, fitness=1.5, generation=0)

`RunDirectory` knows the file names, how a resume trims generations.csv to its checkpoint, and
which stale states it refuses (a config.json of another configuration, rows without a
checkpoint); the driver (tmaze_evolver.run) only says what happened. Every write goes through
an atomic replace (tmaze_evolver.checkpoint), the CSV's appends aside, which a resume trims.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tmaze_controller.genome import JSON_FORMAT, JSON_LAYOUT, JSON_VERSION, save_genome
from tmaze_evolver.checkpoint import (
    Checkpoint,
    CheckpointError,
    ConfigMismatchError,
    atomic_write_bytes,
    config_differences,
    describe_differences,
    has_checkpoint,
    json_bytes,
    load_checkpoint,
    read_json,
    remove_temporaries,
    save_checkpoint,
)
from tmaze_evolver.config import migrate_config
from tmaze_sim.errors import UserError

CSV_NAME = "generations.csv"
CONFIG_NAME = "config.json"
BEST_NPY_NAME = "best_genome.npy"
BEST_JSON_NAME = "best_genome.json"
TIMING_COLUMNS = ("elapsed_s", "time_s")
CSV_COLUMNS = (
    "generation",
    "best",
    "mean",
    "median",
    "best_so_far",
    "mean_steps_best",
    *TIMING_COLUMNS,
)
# What a run begun today records beside them: whether its best network can hold a state.
DYNAMICS_COLUMNS = ("rho_best", "lyapunov_best", "saturated_best")
RUN_COLUMNS = (*CSV_COLUMNS, *DYNAMICS_COLUMNS)


def csv_line(values: Sequence[str]) -> str:
    """One CSV row, as generations.csv holds it."""
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerow(values)
    return buffer.getvalue()


class RunDirectory:
    """The folder of one run of `this_run` (run_config's form: the configuration, run index and
    run seed), created if missing; what a kill left mid-write is removed."""

    def __init__(self, path: Path, this_run: dict[str, Any]) -> None:
        self.path = Path(path)
        self.this_run = this_run
        self.path.mkdir(parents=True, exist_ok=True)
        remove_temporaries(self.path)

    @property
    def csv_path(self) -> Path:
        return self.path / CSV_NAME

    def has_checkpoint(self) -> bool:
        return has_checkpoint(self.path)

    def load_checkpoint(self, check: Callable[[Checkpoint], object]) -> Checkpoint:
        """The latest usable checkpoint of this configuration (tmaze_evolver.checkpoint)."""
        return load_checkpoint(self.path, self.this_run, migrate=migrate_config, check=check)

    def save_checkpoint(self, state: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
        save_checkpoint(self.path, self.this_run, state, arrays)

    def begin(self, columns: Sequence[str], resume: bool) -> None:
        """A fresh run: config.json and generations.csv's header, refusing a config.json of
        another configuration and, on resume, rows that no checkpoint covers."""
        if resume:
            self._refuse_generations_without_checkpoint()
        self._check_config_file()
        atomic_write_bytes(self.path / CONFIG_NAME, json_bytes(self.this_run))
        atomic_write_bytes(self.csv_path, csv_line(list(columns)).encode())

    def resume_rows(self, generations_done: int) -> tuple[str, ...]:
        """Drop rows the checkpoint does not cover (written just before a kill), keeping the
        header; return the header's columns (a run begun before DYNAMICS_COLUMNS goes on
        without them)."""
        path = self.csv_path
        try:
            lines = path.read_text().splitlines(keepends=True) if path.is_file() else []
        except UnicodeDecodeError as exc:
            raise UserError(f"{path}: not a generations.csv tmaze wrote ({exc})") from None
        header = tuple(lines[0].rstrip("\n").split(",")) if lines else ()
        if header not in (CSV_COLUMNS, RUN_COLUMNS):
            raise UserError(f"{path} is missing or has an unexpected header; cannot resume into it")
        kept = [lines[0]]
        for line in lines[1:]:
            # Rows before the checkpoint's generation were complete when it was written.
            generation = line.split(",", 1)[0]
            try:
                earlier = generation.isdigit() and int(generation) < generations_done
            except ValueError:  # more digits than int() converts: no generation a run reached
                earlier = False
            if earlier:
                kept.append(line)
        atomic_write_bytes(path, "".join(kept).encode())
        return header

    def append_row(self, values: Sequence[str]) -> None:
        with open(self.csv_path, "a", newline="") as f:
            f.write(csv_line(values))

    def save_best(self, genome: np.ndarray, fitness: float, generation: int) -> None:
        """best_genome.npy and best_genome.json (tmaze-genome v1, with fitness and generation)."""
        save_genome(self.path / BEST_NPY_NAME, genome)
        # save_genome's JSON has no room for fitness and generation; load_genome ignores them.
        document = {
            "format": JSON_FORMAT,
            "version": JSON_VERSION,
            "layout": JSON_LAYOUT,
            "genome": np.asarray(genome).tolist(),
            "fitness": fitness,
            "generation": generation,
        }
        atomic_write_bytes(self.path / BEST_JSON_NAME, json.dumps(document).encode())

    def _refuse_generations_without_checkpoint(self) -> None:
        """Resuming a run whose generations.csv has rows but whose checkpoint is gone would
        restart it and overwrite them: refuse instead."""
        path = self.csv_path
        try:
            lines = path.read_text().splitlines() if path.is_file() else []
        except UnicodeDecodeError as exc:
            raise UserError(f"{path}: not a generations.csv tmaze wrote ({exc})") from None
        if len(lines) > 1:
            raise CheckpointError(
                f"{path} records {len(lines) - 1} generation(s) but {self.path} has no "
                "checkpoint to resume them from (deleted?); move the run directory away to start "
                "it afresh"
            )

    def _check_config_file(self) -> None:
        """Refuse to overwrite config.json of a different configuration (a resume before
        generation 1)."""
        path = self.path / CONFIG_NAME
        if not path.is_file():
            return
        try:
            stored = migrate_config(read_json(path))
        except (OSError, ValueError) as exc:
            raise UserError(f"cannot read {path}: {exc}") from exc
        if config_differences(stored, self.this_run):
            raise ConfigMismatchError(
                f"{path} belongs to a different configuration; differing keys: "
                f"{describe_differences(stored, self.this_run)}. Use the original configuration "
                "or another output directory."
            )
