"""The bundled paper-preset agents (config/agents/paper/run_<k>/): each loads, and its best genome
scores its recorded best fitness again on the trials of the generation that found it. The earlier
runs (config/agents/paper-2956b1d/, CPU-dependent numerics, docs/design.md §2.2) load."""

import json
from pathlib import Path

import numpy as np
import pytest

from tmaze_controller.genome import load_genome
from tmaze_evolver.evaluation import trial_seeds_for_generation
from tmaze_evolver.fast import FastEvaluator
from tmaze_study.study import agent_genome_file, bundled_runs

AGENTS = Path(__file__).resolve().parents[1] / "config" / "agents"
BUNDLED = AGENTS / "paper"
LEGACY = AGENTS / "paper-2956b1d"
RUNS = sorted(p.name for p in BUNDLED.glob("run_*"))


def test_the_bundled_runs_are_there_and_well_formed():
    assert RUNS, f"no bundled runs in {BUNDLED}"
    assert [p.name for p in bundled_runs(BUNDLED)] == RUNS


@pytest.mark.slow
@pytest.mark.parametrize("run", RUNS)
def test_a_bundled_best_genome_scores_its_recorded_fitness_again(run):
    run_dir = BUNDLED / run
    config = json.loads((run_dir / "config.json").read_text())
    best = json.loads((run_dir / "best_genome.json").read_text())
    seeds = trial_seeds_for_generation(config["run_seed"], best["generation"], config["trials"])
    result = FastEvaluator().evaluate(
        load_genome(run_dir / "best_genome.json")[None], seeds, config["max_steps"]
    )
    assert float(result.genome_fitness[0]) == best["fitness"]
    load_genome(agent_genome_file(run_dir))


def test_provenance_names_command_commit_and_machine():
    for run_dir in [*BUNDLED.glob("run_*"), *LEGACY.glob("run_*")]:
        provenance = json.loads((run_dir / "provenance.json").read_text())
        assert {"command", "commit", "machine", "wall_time_s"} <= set(provenance)
        assert np.isfinite(provenance["wall_time_s"])
        assert run_dir.parent == LEGACY or "numerics" in provenance


def test_the_runs_of_2956b1d_are_kept_as_agents():
    runs = bundled_runs(LEGACY)
    assert [p.name for p in runs] == ["run_0", "run_1", "run_2"]
    for run_dir in runs:
        provenance = json.loads((run_dir / "provenance.json").read_text())
        assert provenance["commit"] in {"551e12c", "2956b1d"}
