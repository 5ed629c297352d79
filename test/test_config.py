"""Composed configuration (tmaze_evolver/config.py): an EvolutionConfig holding a GAConfig, one
override table for the command line, evolver_node and the study, one name per back-end, and
the flat stored form of earlier versions (test/fixtures/flat_config) still read and resumed."""

import argparse
import csv
import hashlib
import json
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from tmaze_analysis.curves import PAPER_BUDGET, run_budget
from tmaze_cli.main import main
from tmaze_controller.genome import GENOME_LENGTH
from tmaze_evolver.checkpoint import META_FILE, ConfigMismatchError, load_checkpoint
from tmaze_evolver.config import (
    OVERRIDES,
    PRESETS,
    EvolutionConfig,
    add_override_arguments,
    backend_name,
    evolution_config,
    migrate_config,
    override_value,
    overrides_given,
)
from tmaze_evolver.fast import FastEvaluator
from tmaze_evolver.ga import GAConfig
from tmaze_evolver.run import CSV_COLUMNS, TIMING_COLUMNS, run_config, run_evolution
from tmaze_sim.errors import UserError
from tmaze_study.study import STUDY_PRESETS, Study, study_for

FIXTURES = Path(__file__).resolve().parent / "fixtures" / "flat_config"
BUNDLED = Path(__file__).resolve().parents[1] / "config" / "agents" / "paper"
# The configuration of the fixture run (its flat config.json, rebuilt): the smoke preset's runs
# and trials, with its own numbers.
FIXTURE_RUN = replace(
    evolution_config("smoke", {"generations": 3, "population": 2, "max_steps": 30, "seed": 7}),
    validation_candidates=1,
    validation_trials=1,
)


def as_json(document):
    return json.loads(json.dumps(document))


def rows(run_dir: Path) -> list[dict]:
    with open(run_dir / "generations.csv", newline="") as f:
        # the fixtures' columns: a run begun today records DYNAMICS_COLUMNS beside them
        kept = [c for c in CSV_COLUMNS if c not in TIMING_COLUMNS]
        return [{k: r[k] for k in kept} for r in csv.DictReader(f)]


# --- shape -------------------------------------------------------------------------------------


def test_the_ga_fields_are_the_ga_configs_and_written_once():
    config = PRESETS["quick"]
    assert isinstance(config.ga, GAConfig) and config.ga.genome_length == GENOME_LENGTH
    stored = config.to_dict()
    ga_fields = set(GAConfig.__dataclass_fields__)
    assert set(stored["ga"]) == ga_fields
    assert not ga_fields & (set(stored) - {"ga"})
    assert config.max_control_steps == 1 * 30 * 30 * 3 * 5000
    with pytest.raises(ValueError, match="genome_length"):
        EvolutionConfig(ga=GAConfig(genome_length=10))
    with pytest.raises(ValueError, match="population"):
        evolution_config("smoke", {"population": 1})  # the GA's own check


def test_presets_keep_the_values_of_the_flat_form():
    """study_presets.json: every study preset (and so every evolution preset) as the flat form
    wrote it; migrated, each equals today's."""
    old = json.loads((FIXTURES / "study_presets.json").read_text())
    assert set(old) == set(STUDY_PRESETS) == set(PRESETS)
    for name, study in old.items():
        assert migrate_config(study["evolution"]) == PRESETS[name].to_dict(), name
        current = as_json(STUDY_PRESETS[name].to_dict())
        assert {**study, "evolution": migrate_config(study["evolution"])} == current, name


# --- one override table ------------------------------------------------------------------------


def test_the_override_table_serves_the_command_line_the_node_and_the_study():
    cli = ["--runs", "2", "--generations", "3", "--population", "8", "--trials", "4"]
    cli += ["--steps", "90", "--seed", "11", "--reevaluate-top", "2", "--reevaluate-trials", "6"]
    parser = argparse.ArgumentParser()
    add_override_arguments(parser)
    given = overrides_given(parser.parse_args(cli))
    assert set(given) == {o.name for o in OVERRIDES}
    config = evolution_config("smoke", given)
    assert (config.runs, config.generations, config.ga.population) == (2, 3, 8)
    assert (config.trials, config.max_steps, config.seed) == (4, 90, 11)
    assert (config.reevaluate_top, config.reevaluate_trials) == (2, 6)
    assert {o.name: override_value(config, o.name) for o in OVERRIDES} == given
    # the node's parameters arrive by the same names, unset ones as None
    node = {o.name: None for o in OVERRIDES} | {"population": 8, "max_steps": 90}
    expected = replace(
        PRESETS["smoke"], max_steps=90, ga=replace(PRESETS["smoke"].ga, population=8)
    )
    assert evolution_config("smoke", node) == expected
    # the study applies them to its preset's evolution
    study = study_for("quick", runs=2, generations=3)
    assert study.evolution == evolution_config("quick", {"runs": 2, "generations": 3})
    assert study_for("quick") == STUDY_PRESETS["quick"]
    with pytest.raises(ValueError, match="no override 'steps'"):
        evolution_config("smoke", {"steps": 90})
    with pytest.raises(ValueError, match="preset"):
        evolution_config("huge", {})


def test_one_name_per_back_end():
    assert backend_name("fast", ("fast", "ray")) == "fast"
    for name in ("gpu", "local"):
        with pytest.raises(UserError, match="backend must be one of fast, ros"):
            backend_name(name, ("fast", "ros"))


def test_cli_refuses_a_back_end_it_does_not_have(tmp_path, capsys):
    argv = ["evolve", "--preset", "smoke", "--out", str(tmp_path / "run"), "--backend", "local"]
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    assert "invalid choice: 'local'" in capsys.readouterr().err


# --- stored forms of earlier versions ----------------------------------------------------------


def test_a_flat_config_json_migrates_to_the_current_form():
    flat = json.loads((FIXTURES / "run_0" / "config.json").read_text())
    assert "population" in flat and "ga" not in flat  # the fixture is of the old form
    assert migrate_config(flat) == as_json(run_config(FIXTURE_RUN, 0))
    assert migrate_config(migrate_config(flat)) == migrate_config(flat)
    current = run_config(FIXTURE_RUN, 0)
    assert migrate_config(current) == current


def test_the_bundled_paper_agents_config_reads_as_the_paper_preset():
    # run_<K> is `tmaze evolve --preset paper --runs 1 --seed K`: its only run, index 0
    for run_dir in sorted(
        [*BUNDLED.glob("run_*"), *BUNDLED.with_name("paper-2956b1d").glob("run_*")]
    ):
        stored = json.loads((run_dir / "config.json").read_text())
        seed = int(run_dir.name.removeprefix("run_"))
        expected = run_config(evolution_config("paper", {"runs": 1, "seed": seed}), 0)
        assert migrate_config(stored) == as_json(expected), run_dir
        assert run_budget(run_dir) == PAPER_BUDGET


def test_run_budget_reads_both_forms(tmp_path):
    assert run_budget(FIXTURES / "run_0") == {
        "generations": 3,
        "population": 2,
        "trials": 2,
        "max_steps": 30,
    }
    (tmp_path / "config.json").write_text(json.dumps(run_config(FIXTURE_RUN, 0)))
    assert run_budget(tmp_path) == run_budget(FIXTURES / "run_0")


def test_an_old_checkpoint_resumes_to_the_uninterrupted_old_result(tmp_path):
    """The fixture run, stopped at generation 2 by the old code, resumed by this code, ends
    exactly where the old code's uninterrupted run of the same configuration ended."""
    out = tmp_path / "out"
    shutil.copytree(FIXTURES / "run_0", out / "run_0")
    flat = json.loads((out / "run_0" / META_FILE).read_text())["config"]
    assert "population" in flat and "ga" not in flat
    checkpoint = load_checkpoint(out / "run_0", run_config(FIXTURE_RUN, 0), migrate_config)
    assert checkpoint.config == as_json(run_config(FIXTURE_RUN, 0))
    assert checkpoint.state["ga"]["generation"] == 2  # written before the strategy seam

    expected = json.loads((FIXTURES / "expected_run_0.json").read_text())
    summaries = run_evolution(
        FIXTURE_RUN, out, FastEvaluator(nthread=1), resume=True, progress=False
    )
    assert summaries[0].completed and summaries[0].generations_done == expected["generation"]
    run_dir = out / "run_0"
    assert rows(run_dir) == expected["generations"]
    latest = json.loads((run_dir / META_FILE).read_text())
    assert latest["config"] == as_json(run_config(FIXTURE_RUN, 0))  # written in the new form
    with np.load(run_dir / latest["arrays_file"]) as arrays:
        for name in ("population", "best_genome"):
            digest = hashlib.sha256(np.ascontiguousarray(arrays[name]).tobytes()).hexdigest()
            assert digest == expected[f"{name}_sha256"], name
    assert json.loads((run_dir / "validation.json").read_text()) == expected["validation"]
    # and the run, its config.json still flat, its checkpoint now new, resumes as done
    again = run_evolution(FIXTURE_RUN, out, FastEvaluator(nthread=1), resume=True, progress=False)
    assert again[0].completed


def test_an_old_checkpoint_of_another_configuration_is_still_refused(tmp_path):
    shutil.copytree(FIXTURES / "run_0", tmp_path / "run_0")
    other = evolution_config(FIXTURE_RUN, {"population": 3})
    with pytest.raises(ConfigMismatchError, match=r"ga\.population: 2 -> 3"):
        run_evolution(other, tmp_path, FastEvaluator(nthread=1), resume=True, progress=False)


def test_an_old_config_json_of_an_unstarted_run_is_accepted_on_resume(tmp_path):
    (tmp_path / "run_0").mkdir()
    shutil.copy(FIXTURES / "run_0" / "config.json", tmp_path / "run_0" / "config.json")
    summaries = run_evolution(
        FIXTURE_RUN, tmp_path, FastEvaluator(nthread=1), resume=True, progress=False
    )
    assert summaries[0].completed
    expected = json.loads((FIXTURES / "expected_run_0.json").read_text())
    assert rows(tmp_path / "run_0") == expected["generations"]


@pytest.mark.parametrize("preset", sorted(STUDY_PRESETS))
def test_an_old_study_json_is_the_same_study(tmp_path, preset):
    old = json.loads((FIXTURES / "study_presets.json").read_text())[preset]
    (tmp_path / "study.json").write_text(json.dumps(old, indent=2))
    Study(STUDY_PRESETS[preset], tmp_path)  # accepted, not "a different study"
    assert json.loads((tmp_path / "study.json").read_text()) == old  # and left as it was
    with pytest.raises(ValueError, match=r"evolution\.ga\.population"):
        Study(_other_population(preset), tmp_path)


def _other_population(preset: str):
    study = STUDY_PRESETS[preset]
    return replace(study, evolution=evolution_config(study.evolution, {"population": 7}))
