"""Genetic algorithm: ranking, crossover, mutation, elitism, determinism and checkpoint state."""

import json

import numpy as np
import pytest

from tmaze_evolver.ga import (
    GAConfig,
    GeneticAlgorithm,
    gaussian_mutation,
    initial_population,
    linear_ranking_probabilities,
    mutation_std,
    two_point_crossover,
)


def small_config(**overrides):
    params = {"population": 10, "genome_length": 40}
    params.update(overrides)
    return GAConfig(**params)


@pytest.mark.parametrize("n", [2, 5, 50])
@pytest.mark.parametrize("s", [1.0, 1.5, 2.0])
def test_ranking_probabilities_sum_to_one_and_are_linear(n, s):
    p = linear_ranking_probabilities(n, s)
    assert p.shape == (n,)
    assert p.sum() == pytest.approx(1.0)
    assert np.all(p >= 0)
    diffs = np.diff(p)
    np.testing.assert_allclose(diffs, diffs[0], atol=1e-15)
    assert p[0] == pytest.approx((2 - s) / n)  # worst
    assert p[-1] == pytest.approx(s / n)  # best: s times the average


def test_ranking_respects_rank_order_and_validates():
    p = linear_ranking_probabilities(50)
    assert np.all(np.diff(p) > 0)
    np.testing.assert_allclose(linear_ranking_probabilities(7, 1.0), 1 / 7)
    np.testing.assert_allclose(linear_ranking_probabilities(1), [1.0])
    for bad in (0.9, 2.1):
        with pytest.raises(ValueError, match="selection_pressure"):
            linear_ranking_probabilities(10, bad)
    with pytest.raises(ValueError):
        linear_ranking_probabilities(0)


def test_two_point_crossover_takes_three_nonempty_segments_from_two_parents():
    rng = np.random.default_rng(1)
    length = 12
    a, b = np.zeros(length), np.ones(length)
    cuts_seen = set()
    for _ in range(2000):
        child = two_point_crossover(a, b, rng)
        switches = np.flatnonzero(np.diff(child) != 0) + 1
        assert len(switches) == 2, child  # a..a b..b a..a, every segment non-empty
        c1, c2 = switches
        assert 0 < c1 < c2 < length
        assert np.all(child[:c1] == 0) and np.all(child[c1:c2] == 1) and np.all(child[c2:] == 0)
        cuts_seen.add((int(c1), int(c2)))
    assert len(cuts_seen) == (length - 1) * (length - 2) // 2  # every pair of inner cuts occurs


def test_crossover_genes_come_from_the_parent_at_the_same_locus():
    rng = np.random.default_rng(2)
    a, b = rng.normal(size=100), rng.normal(size=100)
    child = two_point_crossover(a, b, rng)
    assert np.all((child == a) | (child == b))
    assert 0 < np.sum(child == b) < 100
    with pytest.raises(ValueError, match="3 genes"):
        two_point_crossover(np.zeros(2), np.ones(2), rng)
    with pytest.raises(ValueError):
        two_point_crossover(np.zeros(5), np.ones(6), rng)


def test_mutation_std_follows_paper_equation():
    assert mutation_std(0) == pytest.approx(0.3)
    assert mutation_std(50) == pytest.approx(0.15)
    assert mutation_std(100) == pytest.approx(0.1)
    assert mutation_std(199) == pytest.approx(0.3 * 50 / 249)
    with pytest.raises(ValueError):
        mutation_std(-1)


def test_gaussian_mutation_rate_and_std():
    rng = np.random.default_rng(3)
    n = 400_000
    genome = rng.normal(size=n)
    original = genome.copy()
    mutated = gaussian_mutation(genome, 0.06, 0.2, rng)
    changed = mutated != genome
    # Binomial standard error sqrt(0.06 * 0.94 / n) ~ 3.8e-4; 5 sigma tolerance.
    assert changed.mean() == pytest.approx(0.06, abs=2e-3)
    deltas = (mutated - genome)[changed]
    assert deltas.mean() == pytest.approx(0.0, abs=0.01)
    assert deltas.std() == pytest.approx(0.2, rel=0.02)
    np.testing.assert_array_equal(genome, original)  # a copy is mutated, not the input
    np.testing.assert_array_equal(gaussian_mutation(genome, 0.0, 0.3, rng), genome)


def test_initial_population_distribution():
    pop = initial_population(50, 7150, np.random.default_rng(4), scale=0.3)
    assert pop.shape == (50, 7150) and pop.dtype == np.float64
    assert pop.mean() == pytest.approx(0.0, abs=0.01)
    assert pop.std() == pytest.approx(0.3, rel=0.01)


def test_config_defaults_are_the_papers_and_are_validated():
    cfg = GAConfig()
    assert (cfg.population, cfg.genome_length, cfg.n_elites) == (50, 7150, 5)
    assert (cfg.mutation_rate, cfg.mutation_std0, cfg.crossover_rate) == (0.06, 0.3, 1.0)
    assert GAConfig(population=6).n_elites == 1
    assert GAConfig(population=15).n_elites == 2  # 1.5 rounds half up
    for bad in (
        {"population": 1},
        {"elite_fraction": 1.0},
        {"mutation_rate": 1.5},
        {"selection_pressure": 2.5},
        {"crossover_rate": -0.1},
        {"genome_length": 2},
    ):
        with pytest.raises(ValueError):
            GAConfig(**bad)


def test_ask_is_idempotent_and_consumes_no_randomness():
    cfg = small_config()
    a, b = GeneticAlgorithm(cfg, 7), GeneticAlgorithm(cfg, 7)
    np.testing.assert_array_equal(a.ask(), a.ask())
    fitness = np.arange(cfg.population, dtype=float)
    a.tell(fitness)
    b.tell(fitness)
    np.testing.assert_array_equal(a.ask(), b.ask())


def test_same_seed_same_evolution_other_seed_differs():
    cfg = small_config()
    runs = []
    for seed in (5, 5, 6):
        ga = GeneticAlgorithm(cfg, seed)
        for _ in range(3):
            ga.tell(-np.sum(ga.ask() ** 2, axis=1))
        runs.append(ga.ask())
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.array_equal(runs[0], runs[2])


def test_elites_survive_unchanged_into_next_ask():
    cfg = small_config(population=20)  # 2 elites
    ga = GeneticAlgorithm(cfg, 11)
    population = ga.ask()
    fitness = np.random.default_rng(0).normal(size=cfg.population)
    ga.tell(fitness)
    top = np.argsort(-fitness)[: cfg.n_elites]
    nxt = ga.ask()
    np.testing.assert_array_equal(nxt[: cfg.n_elites], population[top])
    assert ga.generation == 1
    assert ga.best_fitness == fitness.max()
    np.testing.assert_array_equal(ga.best_genome, population[np.argmax(fitness)])
    # Non-elites are new (crossover + mutation make a copy of a parent astronomically unlikely).
    for child in nxt[cfg.n_elites :]:
        assert not any(np.array_equal(child, parent) for parent in population)


def test_selection_follows_linear_ranking():
    # Without crossover and mutation each child is a copy of its first parent, whose rank can be
    # read off; its frequency must match Baker's probabilities.
    cfg = small_config(population=10, elite_fraction=0.0, crossover_rate=0.0, mutation_rate=0.0)
    counts = np.zeros(cfg.population)
    fitness_rng = np.random.default_rng(1)
    for seed in range(300):
        ga = GeneticAlgorithm(cfg, seed)
        population = ga.ask()
        fitness = fitness_rng.permutation(cfg.population).astype(float)
        ga.tell(fitness)
        for child in ga.ask():
            parent = int(np.flatnonzero(np.all(population == child, axis=1))[0])
            counts[int(np.argsort(np.argsort(fitness))[parent])] += 1  # rank from the worst
    expected = linear_ranking_probabilities(cfg.population) * counts.sum()
    chi2 = np.sum((counts - expected) ** 2 / expected)
    assert chi2 < 27.9  # chi-square, 9 degrees of freedom, p = 0.001
    assert counts[-1] > 2 * counts[0]  # the best is picked 1.5 / 0.5 = 3 times as often


def test_mutation_std_decays_with_the_generation_inside_the_ga():
    cfg = small_config(population=10, genome_length=4000, crossover_rate=0.0)
    ga = GeneticAlgorithm(cfg, 3)
    measured = {}
    for generation in range(51):
        population = ga.ask()
        ga.tell(np.arange(cfg.population, dtype=float))
        if generation in (0, 50):
            deltas = []
            for child in ga.ask()[cfg.n_elites :]:
                parent = population[np.argmax(np.sum(population == child, axis=1))]
                changed = child != parent
                deltas.append((child - parent)[changed])
                assert changed.mean() == pytest.approx(0.06, abs=0.02)
            measured[generation] = np.concatenate(deltas).std()
    assert measured[0] == pytest.approx(mutation_std(0), rel=0.08)
    assert measured[50] == pytest.approx(mutation_std(50), rel=0.08)


def test_tell_validates_fitness():
    ga = GeneticAlgorithm(small_config(), 0)
    with pytest.raises(ValueError, match="expected 10"):
        ga.tell(np.zeros(9))
    with pytest.raises(ValueError, match="finite"):
        ga.tell(np.full(10, np.nan))
    assert ga.generation == 0


def test_state_round_trip_continues_identically():
    cfg = small_config()
    ga = GeneticAlgorithm(cfg, 9)
    for _ in range(2):
        ga.tell(-np.sum(ga.ask() ** 2, axis=1))
    arrays, meta = ga.state_dict()
    restored = GeneticAlgorithm.from_state(cfg, dict(arrays), json.loads(json.dumps(meta)))
    assert restored.generation == ga.generation == 2
    assert restored.best_fitness == ga.best_fitness
    for g in (ga, restored):
        for _ in range(3):
            g.tell(-np.sum(g.ask() ** 2, axis=1))
    np.testing.assert_array_equal(ga.ask(), restored.ask())
    np.testing.assert_array_equal(ga.best_genome, restored.best_genome)


def test_state_before_first_tell_and_shape_checks():
    cfg = small_config()
    arrays, meta = GeneticAlgorithm(cfg, 1).state_dict()
    restored = GeneticAlgorithm.from_state(cfg, arrays, json.loads(json.dumps(meta)))
    assert restored.best_genome is None and restored.best_fitness is None
    with pytest.raises(ValueError, match="shape"):
        GeneticAlgorithm.from_state(small_config(genome_length=41), arrays, meta)


def test_a_start_genome_breeds_the_first_population_and_the_random_start_is_unchanged():
    from tmaze_evolver.ga import population_from

    config = GAConfig(population=20)
    start = np.linspace(-1.0, 1.0, config.genome_length)
    ga = GeneticAlgorithm(config, seed=5, start=start)
    first = ga.ask()
    assert np.array_equal(first[0], start)  # the start itself, then its mutants
    changed = np.mean(first[1:] != start, axis=1)
    assert np.all(np.abs(changed - config.mutation_rate) < 0.02)
    assert np.array_equal(GeneticAlgorithm(config, 5).ask(), GeneticAlgorithm(config, 5).ask())
    assert not np.array_equal(GeneticAlgorithm(config, 5).ask()[0], start)
    with pytest.raises(ValueError, match="genes"):
        population_from(start[:10], config, np.random.default_rng(0))
