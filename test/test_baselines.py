"""Behavioural baselines: seeded arm choices driven by the oracle."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from tmaze_analysis.baselines import (
    UNIFORM,
    baselines,
    behaviour_summary,
    demo_settings,
    fitness_comparison,
    memoryless_arms,
    perfect_memory_arms,
    run_oracle,
)
from tmaze_sim.oracle import max_laps


def test_arm_draws_are_functions_of_the_trial_seed():
    assert sorted(perfect_memory_arms(7)) == [1, 2, 3, 4]
    assert perfect_memory_arms(7) == perfect_memory_arms(7)
    assert len({tuple(perfect_memory_arms(s)) for s in range(20)}) > 5
    p = np.array([0.5, 0.5, 0.0, 0.0])
    arms = memoryless_arms(3, p, 400)
    assert arms == memoryless_arms(3, p, 400) and arms != memoryless_arms(4, p, 400)
    assert set(arms) == {1, 2}
    assert abs(np.mean(np.array(memoryless_arms(3, UNIFORM, 4000)) == 4) - 0.25) < 0.03


def test_enough_arms_for_the_timeout():
    # an oracle lap takes about 585 steps; the bound must not be below the laps it can drive
    assert max_laps(5000) >= 5000 // 585 + 1
    assert max_laps(1) == 1


def test_perfect_memory_collects_four_rewards_without_repeats():
    seeds = np.array([11, 12])
    out = run_oracle({"perfect": [perfect_memory_arms(s) for s in seeds]}, seeds, 2600)
    for o in out["perfect"]:
        assert o.repeats == 0 and o.rewards == 4 and o.fitness == 5.0
        assert o.steps < 2600  # ended at home, not by the timeout


def test_oracle_baselines_are_deterministic():
    seeds = np.array([0, 1])
    orders = {
        "a": [memoryless_arms(s, UNIFORM, 2) for s in seeds],
        "b": [perfect_memory_arms(s) for s in seeds],
    }
    first = run_oracle(orders, seeds, 700)
    assert first == run_oracle(orders, seeds, 700)
    assert [o.seed for o in first["a"]] == [0, 1]
    assert all(o.reward_visits == 1 for o in first["a"] + first["b"])  # one lap in 700 steps


def test_baselines_section_per_agent():
    trials = {
        "stuck": [SimpleNamespace(reward_sequence=[2, 2], fitness=0.6, pose=np.zeros((9, 3)))],
        "still": [SimpleNamespace(reward_sequence=[], fitness=0.0, pose=np.zeros((9, 3)))],
    }
    b = baselines(trials, [5, 6], 30, n_permutations=10)
    for name in ("perfect_memory", "memoryless_uniform", "memoryless_agent"):
        assert {"fitness_mean", "steps_mean", "n_trials"} <= set(b[name])
    agents = b["memoryless_agent"]["agents"]
    assert agents["stuck"]["agent_arm_frequencies"] == [0.0, 1.0, 0.0, 0.0]
    assert agents["still"]["frequencies_from"].startswith("uniform")
    assert b["memoryless_agent"]["n_trials"] == 4 and b["perfect_memory"]["steps_mean"] == 30


def test_behaviour_summary_by_hand():
    s = behaviour_summary([5.0, 1.8], [2300, 5000], [[1, 2, 3, 4], [1, 1, 2]])
    assert s["fitness_mean"] == pytest.approx(3.4) and s["steps_mean"] == 3650
    assert s["rewards_mean"] == 3.0 and s["repeats_mean"] == 0.5 and s["n_all_rewards"] == 1


def test_demo_settings_from_bag_metadata():
    def trial(seed, limit):
        return SimpleNamespace(seed=seed, metadata={"max_steps": limit})

    assert demo_settings({"a": [trial(3, 500), trial(4, 500)], "b": [trial(9, 500)]}) == (
        [3, 4],
        500,
    )
    assert demo_settings({"a": [trial(3, 500)], "b": [trial(9, 400)]}) is None
    assert demo_settings({"a": [SimpleNamespace(seed=1, metadata={})]}) is None


def test_fitness_comparison():
    def s(mean, sd, n=20):
        return {"fitness_mean": mean, "fitness_sd": sd, "n_trials": n}

    assert fitness_comparison(s(2.0, 0.5), s(4.0, 1.0)) == "below"
    assert fitness_comparison(s(4.0, 0.5), s(3.9, 1.0)) == "not distinguishable from"
    assert fitness_comparison(s(5.0, 0.0), s(1.0, 0.0)) == "above"
    assert fitness_comparison(s(5.0, None), s(1.0, 0.0)) == "n/a"
    assert fitness_comparison(s(5.0, 0.1, 1), s(1.0, 0.1)) == "n/a"
