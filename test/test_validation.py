"""Choosing a run's agent on fresh validation seeds (tmaze_evolver.validation)."""

import json
import threading
from dataclasses import replace

import numpy as np
import pytest
from test_evolution_run import TOY, ToyEvaluator

from tmaze_controller.genome import GENOME_LENGTH, load_genome
from tmaze_evolver.evaluation import EvaluationResult, trial_seeds_for_generation
from tmaze_evolver.run import run_evolution
from tmaze_evolver.validation import (
    AGENT_NAME,
    Candidates,
    choose_agent,
    read_validation,
    validation_seeds,
)


class LuckyEvaluator:
    """Genome k's true fitness is -k; genome 0 is unlucky on training seeds, so its training
    score is the worst though it is the best genome."""

    def evaluate(self, genomes, trial_seeds, max_steps):
        truth = -genomes[:, 0]
        fitness = np.repeat(truth[:, None], len(trial_seeds), axis=1)
        zeros = np.zeros(fitness.shape, np.int64)
        seqs = [[[] for _ in trial_seeds] for _ in genomes]
        return EvaluationResult(fitness, zeros + max_steps, zeros, zeros, zeros, zeros, seqs)


def test_validation_seeds_are_their_own_stream():
    seeds = validation_seeds(7, 20)
    assert seeds.tolist() == validation_seeds(7, 20).tolist()
    assert len(set(seeds.tolist())) == 20
    training = {int(s) for g in range(200) for s in trial_seeds_for_generation(7, g, 5)}
    assert not training & set(seeds.tolist())


def test_candidates_keep_the_last_generations_and_round_trip(tmp_path):
    c = Candidates.empty(3, GENOME_LENGTH)
    for g in range(5):
        c.add(g, np.full(GENOME_LENGTH, float(g)), 10.0 + g)
    assert c.generations.tolist() == [2, 3, 4]
    c.save(tmp_path)
    back = Candidates.load(tmp_path, 3, GENOME_LENGTH)
    assert np.array_equal(back.genomes, c.genomes) and back.fitness.tolist() == [12.0, 13.0, 14.0]
    assert back.before(4).generations.tolist() == [2, 3]


def test_the_agent_is_the_best_on_validation_not_in_training():
    c = Candidates.empty(3, GENOME_LENGTH)
    for g, (value, training) in enumerate([(2.0, 5.0), (0.0, 1.0), (1.0, 3.0)]):
        c.add(g, np.full(GENOME_LENGTH, value), training)
    record = choose_agent(c, LuckyEvaluator(), validation_seeds(0, 4), 100)
    assert record["chosen"] == 1
    assert [x["validation_fitness_mean"] for x in record["candidates"]] == [-2.0, 0.0, -1.0]
    with pytest.raises(ValueError, match="no candidates"):
        choose_agent(Candidates.empty(3, GENOME_LENGTH), LuckyEvaluator(), np.arange(2), 100)


def test_a_run_writes_its_validated_agent_and_a_resumed_run_the_same(tmp_path):
    config = replace(TOY, validation_candidates=3, validation_trials=4)
    run_evolution(config, tmp_path / "a", ToyEvaluator(), progress=False)
    a = read_validation(tmp_path / "a" / "run_0")
    assert [c["generation"] for c in a["candidates"]] == [2, 3, 4]
    assert len(a["seeds"]) == 4
    agent = load_genome(tmp_path / "a" / "run_0" / AGENT_NAME)
    document = json.loads((tmp_path / "a" / "run_0" / AGENT_NAME).read_text())
    chosen = a["candidates"][a["chosen"]]
    assert document["validation_fitness_mean"] == chosen["validation_fitness_mean"]
    # stopped after 3 generations, then resumed: the same candidates and the same agent
    stop = threading.Event()

    def after(record):
        if record.generation == 2:
            stop.set()

    run_evolution(
        config, tmp_path / "b", ToyEvaluator(), progress=False, stop=stop, on_generation=after
    )
    assert read_validation(tmp_path / "b" / "run_0") is None
    run_evolution(config, tmp_path / "b", ToyEvaluator(), resume=True, progress=False)
    assert read_validation(tmp_path / "b" / "run_0") == a
    assert np.array_equal(load_genome(tmp_path / "b" / "run_0" / AGENT_NAME), agent)
