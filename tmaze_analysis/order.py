"""Order effects: how each agent moves from one reward arm to the next (paper Fig. transition).

Transitions are counted between consecutive reward visits within a trial (repeats included, so a
repeat of the same arm is a diagonal entry), never across trials. Each row is normalised to the
probabilities of the next arm given the current one; an arm never followed by another visit in
the data has a row of zeros (no evidence, rather than NaN or a uniform guess).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from tmaze_analysis.decoding import Trial

N_ARMS = 4
STRONG_TRANSITION = 0.33  # the paper draws only transitions above this probability
PERFECT_FITNESS = 5.0


def transition_counts(
    reward_sequences: Iterable[Sequence[int]], n_arms: int = N_ARMS
) -> np.ndarray:
    """(n_arms, n_arms) counts of visits to arm j right after arm i (arms numbered from 1)."""
    counts = np.zeros((n_arms, n_arms), np.int64)
    for seq in reward_sequences:
        arms = np.asarray(seq, np.int64) - 1
        np.add.at(counts, (arms[:-1], arms[1:]), 1)
    return counts


def row_normalise(counts: np.ndarray) -> np.ndarray:
    """Rows scaled to sum to one; all-zero rows stay zero."""
    totals = counts.sum(axis=1, keepdims=True)
    return np.divide(counts, totals, out=np.zeros(counts.shape), where=totals > 0)


def transition_matrix(
    reward_sequences: Iterable[Sequence[int]], n_arms: int = N_ARMS
) -> np.ndarray:
    """(n_arms, n_arms) probabilities of moving from arm i (row) to arm j (column)."""
    return row_normalise(transition_counts(reward_sequences, n_arms))


def strong_transitions(matrix: np.ndarray, threshold: float = STRONG_TRANSITION) -> list[dict]:
    """The transitions with probability above `threshold`, arms numbered from 1."""
    rows, cols = np.nonzero(matrix > threshold)
    return [
        {"from": int(i) + 1, "to": int(j) + 1, "p": float(matrix[i, j])}
        for i, j in zip(rows, cols, strict=True)
    ]


def agent_order_effects(trials: Sequence[Trial]) -> dict[str, Any]:
    """Transition matrix, counts, the most common visit order and the orders of perfect trials."""
    sequences = [list(map(int, t.reward_sequence)) for t in trials]
    counts = transition_counts(sequences)
    matrix = row_normalise(counts)
    order, n = Counter(map(tuple, sequences)).most_common(1)[0] if sequences else ((), 0)
    return {
        "matrix": matrix.tolist(),
        "counts": counts.tolist(),
        "n_trials": len(sequences),
        "n_transitions": int(counts.sum()),
        "most_common_order": list(order),
        "most_common_order_trials": n,
        "perfect_orders": [
            s
            for s, t in zip(sequences, trials, strict=True)
            if t.fitness is not None and np.isclose(t.fitness, PERFECT_FITNESS)
        ],
        "strong_transitions": strong_transitions(matrix),
    }


def order_effects(trials_by_agent: Mapping[str, Sequence[Trial]]) -> dict[str, Any]:
    """Per-agent order effects and how many distinct most-common orders the agents have."""
    agents = {a: agent_order_effects(trials) for a, trials in trials_by_agent.items()}
    distinct = {tuple(v["most_common_order"]) for v in agents.values()}
    return {"agents": agents, "n_distinct_orders": len(distinct)}
