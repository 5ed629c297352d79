"""The memory statistic on reward sequences whose memory is known."""

from __future__ import annotations

import numpy as np
import pytest

from tmaze_analysis.memory import (
    arm_frequencies,
    lap_matrix,
    memory_statistic,
    memory_verdict,
    revisit_probability,
    revisit_terms,
)


def test_revisits_and_the_null_by_hand():
    # laps after the first: 2 (new), 1 (revisit), 1 (revisit) | 3 (revisit)
    seqs = [[1, 2, 1, 1], [3, 3]]
    assert revisit_probability(seqs) == pytest.approx(3 / 4)
    p = arm_frequencies(seqs)
    np.testing.assert_allclose(p, [3 / 6, 1 / 6, 2 / 6, 0])
    r, q, is_lap = revisit_terms(lap_matrix(seqs), p)
    assert r[is_lap].tolist() == [False, True, True, True]
    # visited before each lap: {1}, {1, 2}, {1, 2} | {3}
    np.testing.assert_allclose(q[is_lap], [3 / 6, 4 / 6, 4 / 6, 2 / 6])
    m = memory_statistic(seqs, n_permutations=50)
    assert m["n_laps"] == 4 and m["null_mean"] == pytest.approx(13 / 24)


def test_perfect_memory_never_revisits_and_is_significant():
    rng = np.random.default_rng(0)
    seqs = [list(rng.permutation(4) + 1) for _ in range(20)]
    m = memory_statistic(seqs, n_permutations=1000, seed=1)
    assert m["observed"] == 0.0 and m["n_laps"] == 60
    assert m["null_mean"] > 0.4
    assert m["p_permutation"] < 0.01


def test_reordering_a_trial_leaves_its_revisits_unchanged():
    # why the permutation test cannot permute laps within trials
    seq = [1, 2, 2, 3, 1, 1]
    rng = np.random.default_rng(0)
    shuffled = [list(rng.permutation(seq)) for _ in range(5)]
    assert {revisit_probability([s]) for s in shuffled} == {revisit_probability([seq])}


def memoryless_trials(rng, p, n_trials, budget, end_on_four):
    """Independent arms with probabilities p, `budget` laps each; with end_on_four a trial ends
    at its fourth distinct arm, as the task ends it."""
    out = []
    for _ in range(n_trials):
        seq: list[int] = []
        while len(seq) < budget and not (end_on_four and len(set(seq)) == 4):
            seq.append(int(rng.choice(4, p=p)) + 1)
        out.append(seq)
    return out


@pytest.mark.parametrize(
    ("p", "budget", "end_on_four"),
    [((0.25, 0.25, 0.25, 0.25), 6, False), ((0.25, 0.25, 0.25, 0.25), 8, True)],
)
def test_memoryless_choosers_give_a_roughly_uniform_p(p, budget, end_on_four):
    rng = np.random.default_rng(3)
    ps = np.array(
        [
            memory_statistic(
                memoryless_trials(rng, p, 20, budget, end_on_four), n_permutations=200, seed=k
            )["p_permutation"]
            for k in range(60)
        ]
    )
    assert 0.35 < ps.mean() < 0.65
    assert (ps < 0.05).mean() < 0.15
    assert (ps < 0.5).mean() == pytest.approx(0.5, abs=0.2)


def test_seeded_and_undefined_without_laps():
    seqs = [[1, 2, 2], [3, 1, 1, 4]]
    assert memory_statistic(seqs, 100, seed=5) == memory_statistic(seqs, 100, seed=5)
    empty = memory_statistic([[2], []], 100)
    assert empty["n_laps"] == 0 and np.isnan(empty["p_permutation"])


def test_verdicts_in_words():
    rng = np.random.default_rng(0)
    perfect = memory_statistic([list(rng.permutation(4) + 1) for _ in range(10)], 200)
    assert memory_verdict(perfect).endswith(": memory of visited arms")
    stuck = memory_statistic([[1, 1, 1], [2, 2, 2]], 200)
    assert memory_verdict(stuck).endswith(": no evidence of memory")
    assert "untestable" in memory_verdict(memory_statistic([[1]], 10))


def test_a_verdict_without_memory_names_the_smallest_memory_it_excludes():
    from tmaze_analysis.memory import excluded_memory, paired_memory_test, paired_verdict

    # the twin revisits 0.5 more per lap in two pairs, the same in two: a small, unseen effect
    agent = [[1, 2, 3, 4], [1, 2, 3, 4], [1, 2, 1, 2], [1, 2, 1, 2]]
    twin = [[1, 2, 1, 2], [1, 2, 1, 2], [1, 2, 1, 2], [1, 2, 1, 2]]
    test = paired_memory_test(agent, twin, [5.0] * 4, [3.0] * 4)
    high = test["revisit_difference_ci95"][1]
    assert excluded_memory(test) == high > 0
    assert excluded_memory({"revisit_difference_ci95": [-0.3, -0.01]}) == 0.0
    assert f"none saving more than {high:.2f} revisits per lap" in paired_verdict(test, 0.5)
    assert paired_verdict(test, 0.001).endswith("the network carries memory")
