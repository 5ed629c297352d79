"""The strategy seam: one contract over every registered strategy (tmaze_evolver.strategy).

Each strategy must ask the same population until told, learn on a toy objective, and resume
from its state_dict bit for bit, alone and as a run's checkpoint; the Ray back-end's side of the
contract is in test_ray_backend.py.
"""

import json
import threading
from dataclasses import replace

import numpy as np
import pytest
from test_evolution_run import read_rows

from tmaze_cli.main import main
from tmaze_evolver.config import PRESETS, EvolutionConfig, migrate_config, with_strategy
from tmaze_evolver.fast import FastEvaluator
from tmaze_evolver.run import run_config, run_evolution
from tmaze_evolver.strategy import (
    DEFAULT_STRATEGY,
    STRATEGIES,
    SearchSetup,
    make_strategy,
    restore_strategy,
    strategy_settings,
)
from tmaze_sim.errors import UserError
from tmaze_sim.task_config import TASK_PRESETS

GENES = 30
POPULATION = 10  # one shape for every test: evosax compiles its steps once per shape
TARGET = np.linspace(-0.5, 0.5, GENES)


def sphere(genomes: np.ndarray) -> np.ndarray:
    """Higher is better: minus the squared distance to TARGET."""
    return -np.sum((genomes - TARGET) ** 2, axis=1)


def setup(seed: int, start: np.ndarray | None = None) -> SearchSetup:
    return SearchSetup(POPULATION, seed, start, genome_length=GENES)


def settings_of(name: str) -> dict:
    """A strategy's default settings (the GA's: GAConfig's own fields)."""
    if name == DEFAULT_STRATEGY:
        return {}
    return strategy_settings(name)


@pytest.mark.parametrize("name", STRATEGIES)
def test_ask_is_repeatable_and_tell_checks_its_fitness(name):
    strategy = make_strategy(name, settings_of(name), setup(seed=1))
    first = strategy.ask()
    assert first.shape == (POPULATION, GENES) and first.dtype == np.float64
    np.testing.assert_array_equal(strategy.ask(), first)
    with pytest.raises(ValueError, match="fitness"):
        strategy.tell(np.zeros(POPULATION - 1))
    with pytest.raises(ValueError, match="finite"):
        strategy.tell(np.full(POPULATION, np.nan))
    assert strategy.generation == 0
    strategy.tell(sphere(first))
    assert strategy.generation == 1 and strategy.best_generation == 0
    assert strategy.best_fitness == pytest.approx(float(sphere(first).max()))
    assert not np.array_equal(strategy.ask(), first)


@pytest.mark.parametrize("name", STRATEGIES)
def test_each_strategy_learns_a_toy_objective(name):
    settings = settings_of(name)
    if name != DEFAULT_STRATEGY:  # a step of the toy's own scale
        settings = {**settings, **{k: 0.1 for k in ("sigma0", "sigma") if k in settings}}
    strategy = make_strategy(name, settings, setup(seed=2))
    first = float(sphere(strategy.ask()).mean())
    while strategy.generation < 40:
        strategy.tell(sphere(strategy.ask()))
    assert float(sphere(strategy.ask()).mean()) > first + 0.5 * abs(first)


@pytest.mark.parametrize("name", STRATEGIES)
def test_a_restored_strategy_continues_bit_for_bit(name):
    settings = settings_of(name)
    start = np.full(GENES, 0.05)
    whole = make_strategy(name, settings, setup(seed=4, start=start))
    for _ in range(3):
        whole.tell(sphere(whole.ask()))
    arrays, meta = whole.state_dict()
    meta = json.loads(json.dumps(meta))  # as a checkpoint stores it
    resumed = restore_strategy(name, settings, setup(seed=4, start=start), arrays, meta)
    assert resumed.generation == whole.generation == 3
    for _ in range(3):
        asked = whole.ask()
        np.testing.assert_array_equal(resumed.ask(), asked)
        whole.tell(sphere(asked))
        resumed.tell(sphere(asked))
    assert resumed.best_fitness == whole.best_fitness
    np.testing.assert_array_equal(resumed.best_genome, whole.best_genome)


@pytest.mark.parametrize("name", [n for n in STRATEGIES if n != DEFAULT_STRATEGY])
def test_a_checkpoint_of_another_history_is_refused(name):
    settings = settings_of(name)
    strategy = make_strategy(name, settings, setup(seed=4))
    strategy.tell(sphere(strategy.ask()))
    arrays, meta = strategy.state_dict()
    with pytest.raises(ValueError, match="best"):
        restore_strategy(name, settings, setup(seed=4), arrays, {**meta, "best_fitness": 9.0})
    with pytest.raises(ValueError, match="library"):
        restore_strategy(name, settings, setup(seed=4), arrays, {**meta, "library_version": "x 0"})


def strategy_config(name: str) -> EvolutionConfig:
    """The smoke preset, 4 generations, in the memory task (a task other than the paper's)."""
    config = replace(PRESETS["smoke"], generations=4, task=TASK_PRESETS["memory"])
    return with_strategy(config, name)


@pytest.mark.parametrize("name", STRATEGIES)
def test_a_run_stopped_and_resumed_equals_the_uninterrupted_run(name, tmp_path):
    """On the fast evaluator in the memory task: stopped after generation 1, resumed, the same
    generations.csv, best genome and agent as the run never stopped."""
    config = strategy_config(name)
    evaluator = FastEvaluator(nthread=1, task=config.task)
    run_evolution(config, tmp_path / "whole", evaluator, progress=False)
    stop = threading.Event()
    run_evolution(
        config,
        tmp_path / "split",
        evaluator,
        progress=False,
        stop=stop,
        on_generation=lambda record: stop.set() if record.generation == 1 else None,
    )
    assert len(read_rows(tmp_path / "split" / "run_0")) == 2
    [resumed] = run_evolution(config, tmp_path / "split", evaluator, resume=True)
    assert resumed.completed
    assert read_rows(tmp_path / "split" / "run_0") == read_rows(tmp_path / "whole" / "run_0")
    for file in ("best_genome.npy", "agent_genome.json"):
        assert (tmp_path / "split" / "run_0" / file).read_bytes() == (
            tmp_path / "whole" / "run_0" / file
        ).read_bytes()
    stored = json.loads((tmp_path / "whole" / "run_0" / "config.json").read_text())
    assert stored["strategy"] == name and stored == run_config(config, 0)


def test_settings_are_recorded_in_full_and_checked():
    config = with_strategy(PRESETS["smoke"], "sep-cma", ["sigma0=0.05"])
    assert config.strategy_settings == {"sigma0": 0.05}
    assert with_strategy(PRESETS["smoke"], "snes").strategy_settings == strategy_settings("snes")
    ga = with_strategy(PRESETS["smoke"], "ga", ["mutation_rate=0.006", "mutation_std0=0.1"])
    assert (ga.ga.mutation_rate, ga.ga.mutation_std0, ga.strategy_settings) == (0.006, 0.1, {})
    for items, message in (
        (["sigma=1"], "no such setting of sep-cma; the settings are sigma0"),
        (["sigma0=big"], "'big' is not a number"),
        (["sigma0=-1"], "sigma0 must be > 0"),
        (["sigma0"], "expected KNOB=VALUE"),
    ):
        with pytest.raises(UserError, match=message):
            with_strategy(PRESETS["smoke"], "sep-cma", items)
    with pytest.raises(UserError, match="no strategy 'nes'; the strategies are ga, sep-cma"):
        with_strategy(PRESETS["smoke"], "nes")
    with pytest.raises(UserError, match="mutation_rate must lie in"):
        with_strategy(PRESETS["smoke"], "ga", ["mutation_rate=2"])


def test_a_configuration_from_before_the_seam_is_the_paper_ga():
    stored = PRESETS["paper"].to_dict()
    del stored["strategy"], stored["strategy_settings"]
    assert migrate_config(stored) == PRESETS["paper"].to_dict()
    assert PRESETS["paper"].strategy == DEFAULT_STRATEGY


def test_the_cli_evolves_with_a_library_strategy(tmp_path, capsys):
    out = tmp_path / "cma"
    size = ["--preset", "smoke", "--generations", "2", "--out", str(out)]
    assert main(["evolve", *size, "--strategy", "sep-cma", "--strategy-set", "sigma0=0.05"]) == 0
    stored = json.loads((out / "run_0" / "config.json").read_text())
    assert (stored["strategy"], stored["strategy_settings"]) == ("sep-cma", {"sigma0": 0.05})
    assert "strategy=sep-cma" in capsys.readouterr().err
    bad = ["evolve", *size[:-1], str(tmp_path / "x"), "--strategy", "snes"]
    assert main([*bad, "--strategy-set", "sigma=1"]) == 2
    assert "--strategy-set sigma: no such setting of snes" in capsys.readouterr().err
