"""The bundled paper-preset agents (config/agents/<task>/run_<k>/, one directory per task preset:
paper, and memory where its runs are bundled): each loads, and its best genome scores its
recorded best fitness again, in the task its config.json records, on the trials of the generation
that found it. The earlier runs (config/agents/paper-2956b1d/, CPU-dependent numerics,
docs/design.md §2.2) load."""

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from tmaze_controller.genome import load_genome
from tmaze_evolver.evaluation import trial_seeds_for_generation
from tmaze_evolver.fast import FastEvaluator
from tmaze_evolver.run import agent_genome_file
from tmaze_sim.task_config import TASK_PRESETS, task_config_from_dict
from tmaze_study.study import bundled_runs

AGENTS = Path(__file__).resolve().parents[1] / "config" / "agents"
BUNDLED = AGENTS / "paper"
LEGACY = AGENTS / "paper-2956b1d"
RUNS = sorted(p.name for p in BUNDLED.glob("run_*"))
# Every bundled run of the current code, of every task preset's directory that exists.
TASK_RUNS = sorted(
    f"{task}/{p.name}" for task in TASK_PRESETS for p in (AGENTS / task).glob("run_*")
)


def test_the_bundled_runs_are_there_and_well_formed():
    assert RUNS, f"no bundled runs in {BUNDLED}"
    assert [p.name for p in bundled_runs(BUNDLED)] == RUNS


@pytest.mark.slow
@pytest.mark.parametrize("run", TASK_RUNS)
def test_a_bundled_best_genome_scores_its_recorded_fitness_again(run):
    run_dir = AGENTS / run
    config = json.loads((run_dir / "config.json").read_text())
    task = task_config_from_dict(config.get("task"))
    assert task == TASK_PRESETS[run_dir.parent.name]  # a run sits under its task's name
    best = json.loads((run_dir / "best_genome.json").read_text())
    seeds = trial_seeds_for_generation(config["run_seed"], best["generation"], config["trials"])
    result = FastEvaluator(task=task).evaluate(
        load_genome(run_dir / "best_genome.json")[None], seeds, config["max_steps"]
    )
    assert float(result.genome_fitness[0]) == best["fitness"]
    load_genome(agent_genome_file(run_dir))


def test_provenance_names_command_commit_and_machine():
    for run_dir in [*(AGENTS / r for r in TASK_RUNS), *LEGACY.glob("run_*")]:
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


TRAINED = AGENTS / "trained"
# Every bundled run of tmaze construct: config/agents/trained (paper task), trained-memory, ...
CONSTRUCTED = sorted(
    f"{p.parent.parent.name}/{p.parent.name}"
    for p in AGENTS.glob("*/run_*/config.json")
    if json.loads(p.read_text()).get("method") == "construction"
)


def test_the_constructed_networks_are_bundled_runs_with_provenance():
    assert "trained/run_0" in CONSTRUCTED
    for run_dir in (AGENTS / run for run in CONSTRUCTED):
        assert run_dir in bundled_runs(run_dir.parent)
        provenance = json.loads((run_dir / "provenance.json").read_text())
        assert {"command", "commit", "machine", "wall_time_s", "numerics"} <= set(provenance)
        assert json.loads((run_dir / "config.json").read_text())["method"] == "construction"


@pytest.mark.slow
@pytest.mark.parametrize("run", CONSTRUCTED)
def test_a_constructed_network_scores_its_recorded_validation_again(run):
    run_dir = AGENTS / run
    config = json.loads((run_dir / "config.json").read_text())
    validation = json.loads((run_dir / "validation.json").read_text())
    result = FastEvaluator(task=task_config_from_dict(config["task"])).evaluate(
        load_genome(agent_genome_file(run_dir))[None], validation["seeds"], config["max_steps"]
    )
    assert result.fitness[0].tolist() == validation["fitness"]
    assert result.steps[0].tolist() == validation["steps"]


@pytest.mark.slow
def test_tmaze_construct_makes_the_bundled_network_again(tmp_path):
    """The search through the command, on the chosen cell alone (the whole grid is 12 times the
    trials): the same genome, tuning row and validation; the choice, from the bundled table,
    is the one robust_choice makes."""
    from tmaze_cli.main import main
    from tmaze_study.construct import cell_name, robust_choice

    run_dir = TRAINED / "run_0"
    config = json.loads((run_dir / "config.json").read_text())
    with open(run_dir / "construction.csv", newline="") as f:
        table = list(csv.DictReader(f))
    means = {
        cell_name({k: float(r[k]) for k in config["grid"]}): float(r["mean_fitness"]) for r in table
    }
    assert robust_choice(config["grid"], means) == config["chosen_cell"]
    chosen = {k: config["circuit"][k] for k in config["grid"]}
    args = ["construct", "--out", str(tmp_path / "run"), "--quiet"]
    args += [f"--{k}={v:g}" for k, v in chosen.items()]
    args += ["--trials", str(config["tuning_trials"]), "--seed", str(config["seed"])]
    assert main(args) == 0
    for name in ("agent_genome.json", "validation.json"):
        assert (tmp_path / "run" / name).read_bytes() == (run_dir / name).read_bytes(), name
    with open(tmp_path / "run" / "construction.csv", newline="") as f:
        [row] = list(csv.DictReader(f))
    [bundled] = [r for r in table if r["chosen"] == "1"]
    assert row == bundled
    remade = json.loads((tmp_path / "run" / "config.json").read_text())
    grid = {k: [v] for k, v in chosen.items()}
    assert remade == {**config, "grid": grid}


@pytest.mark.slow
def test_the_constructed_networks_reset_twin_loses_on_40_seeds_it_never_saw():
    """The paired test of the report (docs/design.md §10.6) on the trials of demo seeds 7 and 8
    (7000-7019, 8000-8019), none of them a tuning or validation seed of the construction."""
    from tmaze_analysis.memory import paired_memory_test
    from tmaze_analysis.reactive import agent_twins

    run_dir = TRAINED / "run_0"
    config = json.loads((run_dir / "config.json").read_text())
    seeds = np.r_[7000:7020, 8000:8020]
    assert not set(seeds) & set(config["tuning_seeds"] + config["validation_seeds"])
    twins = agent_twins({"trained": load_genome(agent_genome_file(run_dir))}, seeds, 5000)
    intact, reset = twins["trained"]["intact"].outcomes, twins["trained"]["state_reset"].outcomes
    test = paired_memory_test(
        [o.reward_sequence for o in intact],
        [o.reward_sequence for o in reset],
        [o.fitness for o in intact],
        [o.fitness for o in reset],
    )
    assert test["n_pairs"] == 40
    assert test["p_paired"] < 0.01
