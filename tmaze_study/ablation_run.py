"""The ablation experiment (docs/design.md §10.7, paper Table 1) on the fast evaluator.

    result = run_ablations(genomes, agents, n_trials=20, max_steps=5000, seed=0)
    write_ablation_results(result, "ablation/")

Every agent runs the same trials (trial seeds ``seed * 1000 + i``, as ``tmaze demo``, so the
``none`` condition is the demo) under each of the seven conditions; ablation shuffles are seeded
from (``seed``, trial seed), so a condition's shuffles are the same whichever agents share the
batch. All agents of a condition run together in one batch. Fitness and steps per trial are
tested against no ablation with the Wilcoxon rank-sum test (``ablation_stats``), pooled over
agents as the paper did (5 agents x 20 trials) and per agent.

Output directory:
    ablation_trials.csv            one line per agent, condition and trial (the raw values;
                                   ``tmaze analyze --ablation DIR`` reads this file)
    ablation.csv / .json / .md     the pooled table (the paper's Table 1)
    per_agent/<agent>.csv/.json/.md  the same table for each agent alone
    config.json                    genomes (path, SHA-256), agents, trials, seeds, timing
"""

from __future__ import annotations

import csv
import io
import json
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from tmaze_analysis.ablation_stats import (
    ablation_table,
    write_ablation_csv,
    write_ablation_json,
    write_ablation_markdown,
)
from tmaze_controller.ablation import Ablation
from tmaze_controller.genome import file_sha256
from tmaze_evolver.checkpoint import atomic_write_bytes
from tmaze_evolver.fast import FastEvaluator
from tmaze_sim.batch import DEFAULT_TASK
from tmaze_sim.errors import UserError
from tmaze_sim.task_config import TIMEOUT_STEPS, TaskConfig
from tmaze_study.demo import demo_trial_seeds

CONDITIONS: tuple[Ablation, ...] = tuple(Ablation)  # "none" first: the control
TRIALS_FILE = "ablation_trials.csv"
TRIAL_FIELDS = (
    "agent",
    "condition",
    "trial",
    "seed",
    "fitness",
    "steps",
    "rewards",
    "repeats",
    "reward_visits",
    "routes_completed",
)
_INT_FIELDS = ("trial", "seed", "steps", "rewards", "repeats", "reward_visits", "routes_completed")

Values = dict[str, dict[str, list[float]]]  # {condition: {"fitness": [...], "steps": [...]}}


@dataclass
class AblationResult:
    """Per-trial outcomes of every agent under every condition, and how the run was set up."""

    agents: list[str]
    trials: list[dict[str, Any]]  # TRIAL_FIELDS per agent, condition and trial
    config: dict[str, Any]

    def values(self, agent: str | None = None) -> Values:
        """Fitness and steps per trial by condition, of one agent or pooled over all."""
        return values_by_condition(self.trials, agent)

    def table(self, agent: str | None = None) -> dict[str, Any]:
        """The ablation table, of one agent or pooled."""
        return ablation_table(self.values(agent))


def values_by_condition(trials: Sequence[Mapping[str, Any]], agent: str | None = None) -> Values:
    """{condition: {"fitness": values, "steps": values}} in CONDITIONS order."""
    values: Values = {}
    for t in trials:
        if agent is None or t["agent"] == agent:
            by_metric = values.setdefault(t["condition"], {"fitness": [], "steps": []})
            by_metric["fitness"].append(float(t["fitness"]))
            by_metric["steps"].append(float(t["steps"]))
    order = [c.value for c in CONDITIONS]
    return dict(sorted(values.items(), key=lambda kv: order.index(kv[0])))


def run_ablations(
    genomes: np.ndarray,
    agents: Sequence[str],
    n_trials: int,
    max_steps: int = TIMEOUT_STEPS,
    seed: int = 0,
    *,
    nthread: int = 0,
    progress: bool = True,
    task: TaskConfig = DEFAULT_TASK,
) -> AblationResult:
    """Run every agent on the same n_trials trials under each of the seven conditions."""
    genomes = np.atleast_2d(np.asarray(genomes, np.float64))
    if len(agents) != len(genomes) or len(set(agents)) != len(agents):
        raise UserError(f"need one distinct agent name per genome, got {list(agents)}")
    if max_steps < 1:
        raise UserError(f"--steps must be at least 1, got {max_steps}")
    seeds = demo_trial_seeds(seed, n_trials)
    trials: list[dict[str, Any]] = []
    timing: dict[str, float] = {}
    total = len(CONDITIONS) * max_steps
    with tqdm(total=total, desc="ablate", unit="step", disable=not progress) as bar:

        def advance(*_: object) -> None:
            bar.update(1)

        for index, condition in enumerate(CONDITIONS):
            bar.set_postfix(condition=condition.value)
            start = time.perf_counter()
            outcomes, _ = FastEvaluator(nthread=nthread, ablation=condition, task=task).run(
                genomes, seeds, max_steps, on_step=advance, ablation_seed=seed
            )
            timing[condition.value] = time.perf_counter() - start
            # trials that all end early leave the bar short of this condition's share
            bar.update((index + 1) * max_steps - bar.n)
            for row, o in enumerate(outcomes):
                agent, trial = divmod(row, n_trials)  # rows are genome-major
                outcome = o.to_dict()
                trials.append(
                    {
                        "agent": agents[agent],
                        "condition": condition.value,
                        "trial": trial,
                        **{k: outcome[k] for k in TRIAL_FIELDS[3:]},
                    }
                )
    steps = sum(t["steps"] for t in trials)
    elapsed = sum(timing.values())
    config = {
        "agents": list(agents),
        "trials": n_trials,
        "max_steps": max_steps,
        "seed": seed,
        "ablation_seed": seed,
        "trial_seeds": seeds.tolist(),
        "task": task.to_dict(),
        "conditions": [c.value for c in CONDITIONS],
        "elapsed_s": timing,
        "robot_steps": steps,
        "robot_steps_per_s": steps / max(elapsed, 1e-9),
    }
    return AblationResult(list(agents), trials, config)


def write_trials_csv(trials: Sequence[Mapping[str, Any]], path: Path) -> Path:
    """The per-trial values, one line per agent, condition and trial."""
    text = io.StringIO(newline="")
    writer = csv.DictWriter(text, fieldnames=TRIAL_FIELDS)
    writer.writeheader()
    writer.writerows(trials)
    atomic_write_bytes(Path(path), text.getvalue().encode())
    return Path(path)


def _write_table(table: Mapping[str, Any], stem: Path) -> list[Path]:
    return [
        write_ablation_csv(table, stem.with_suffix(".csv")),
        write_ablation_json(table, stem.with_suffix(".json")),
        write_ablation_markdown(table, stem.with_suffix(".md")),
    ]


def write_ablation_results(
    result: AblationResult,
    out_dir: str | os.PathLike[str],
    genome_files: Sequence[str | os.PathLike[str]] = (),
) -> list[Path]:
    """Write the files listed in the module docstring; returns their paths."""
    out = Path(out_dir)
    (out / "per_agent").mkdir(parents=True, exist_ok=True)
    written = [write_trials_csv(result.trials, out / TRIALS_FILE)]
    written += _write_table(result.table(), out / "ablation")
    for agent in result.agents:
        written += _write_table(result.table(agent), out / "per_agent" / agent)
    config = {
        **result.config,
        "genomes": [
            {"path": str(Path(g).resolve()), "sha256": file_sha256(g)} for g in genome_files
        ],
    }
    atomic_write_bytes(out / "config.json", json.dumps(config, indent=2, allow_nan=False).encode())
    return [*written, out / "config.json"]


def read_ablation_trials(ablation_dir: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The per-trial rows that ``tmaze ablate`` wrote to ``ablation_dir``, checked."""
    path = Path(ablation_dir) / TRIALS_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file (is {ablation_dir} a `tmaze ablate` --out?)")
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        try:
            header = reader.fieldnames
        except UnicodeDecodeError as exc:
            raise UserError(f"{path}: not a CSV file tmaze wrote ({exc})") from None
        if header is None or set(TRIAL_FIELDS) - set(header):
            raise UserError(f"{path}: expected the columns {', '.join(TRIAL_FIELDS)}")
        try:
            rows = [
                {
                    **row,
                    "fitness": float(row["fitness"]),
                    **{k: int(row[k]) for k in _INT_FIELDS},
                }
                for row in reader
            ]
        except (TypeError, ValueError) as exc:
            raise UserError(f"{path}, line {reader.line_num}: {exc}") from None
    known = {c.value for c in CONDITIONS}
    if unknown := sorted({r["condition"] for r in rows} - known):
        raise UserError(f"{path}: unknown conditions {unknown}")
    if not any(r["condition"] == Ablation.NONE for r in rows):
        raise UserError(f"{path}: no trials of the control condition 'none'")
    return rows
