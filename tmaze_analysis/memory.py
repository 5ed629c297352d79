"""Memory of visited arms: how often an agent enters a reward arm it already visited in the trial,
against a memoryless chooser with the agent's own arm frequencies.

A trial's reward sequence s_0, s_1, ... lists the arms (1..4) in the order they were entered,
repeats included; every entry after the first is a lap here. Lap j is a revisit when s_j is among
s_0 .. s_{j-1}. The observed probability is revisits / laps over all of an agent's trials.

The null is a memoryless chooser that draws each lap's arm from the agent's pooled arm
frequencies p: at lap j it enters a visited arm with probability q_j = sum of p over the arms
visited before lap j. ``null_mean`` is the mean of q over the agent's own laps, the revisit
probability that chooser would have had there. Each q_j depends only on the laps before it, so
the excess (observed - null_mean) has expectation zero under the null whatever ends a trial (the
fourth distinct arm or the timeout).

The p-value permutes laps across trials: the agent's laps are pooled, shuffled and dealt back in
the trials' own lap counts, which keeps the arm frequencies and lap counts and destroys which arms
a trial combines. It is one-sided (memory means fewer revisits than the null): the fraction of
permutations whose excess is at most the observed one, counting the observed data as one of them.
Two simpler tests are wrong here:
- permuting laps within a trial changes nothing: a trial's revisits are its laps minus its
  distinct arms, in any order;
- permuting the revisit probability itself: a trial that ends on its fourth distinct arm holds
  the most distinct arms its length allows, and redealt laps hold fewer, so a memoryless chooser
  under the task's ending rule would look like memory (p < 0.05 about half of the time for uniform
  choices with 8 laps' time). The excess compensates for that, as above.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from itertools import pairwise
from typing import Any

import numpy as np
from scipy.stats import norm

from tmaze_analysis.intervals import bootstrap_ci, sign_flip_p
from tmaze_sim.task import N_ARMS

N_PERMUTATIONS = 1000
ALPHA = 0.05  # one-sided level of the memory verdict


def arm_frequencies(sequences: Sequence[Sequence[int]]) -> np.ndarray:
    """(4,) share of each arm among all entries of the sequences (arms 1..4, repeats included);
    raises ValueError when there is no entry."""
    arms = np.concatenate([np.asarray(s, np.int64) for s in sequences] + [np.zeros(0, np.int64)])
    if arms.size == 0:
        raise ValueError("no reward entries to count arm frequencies from")
    return np.bincount(arms - 1, minlength=N_ARMS)[:N_ARMS] / arms.size


def lap_matrix(sequences: Sequence[Sequence[int]]) -> np.ndarray:
    """(trials, longest) arms 0..3 per entry, -1 past a trial's end."""
    longest = max((len(s) for s in sequences), default=0)
    out = np.full((len(sequences), longest), -1, np.int64)
    for i, s in enumerate(sequences):
        out[i, : len(s)] = np.asarray(s, np.int64) - 1
    return out


def revisit_terms(laps: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For lap matrices (..., trials, entries) of arms 0..3 (-1: none): revisit indicator r, the
    memoryless chooser's revisit probability q (sum of p over the arms visited before) and which
    entries are laps (entries after a trial's first)."""
    r, before = revisits(laps)
    q = before @ np.asarray(p, float)
    is_lap = (laps >= 0) & (np.arange(laps.shape[-1]) >= 1)
    return r, q, is_lap


def revisits(laps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For lap matrices (..., trials, entries) of arms 0..3 (-1: none): whether each entry
    revisits an arm, and (..., trials, entries, 4) which arms were visited before it."""
    onehot = laps[..., None] == np.arange(N_ARMS)
    before = (np.cumsum(onehot, axis=-2) - onehot) > 0
    return (before & onehot).any(axis=-1), before


def excess_interval(r: np.ndarray, q: np.ndarray, is_lap: np.ndarray, seed: int = 0) -> list[float]:
    """Bootstrap 95 % interval of the excess (revisits less null) per lap, trials resampled with
    their revisits, null terms and laps together."""
    trial_excess = (r & is_lap).sum(axis=1) - np.where(is_lap, q, 0.0).sum(axis=1)
    return bootstrap_ci(trial_excess, is_lap.sum(axis=1), seed=seed)


def revisit_probability(sequences: Sequence[Sequence[int]]) -> float:
    """Fraction of laps (entries after each trial's first) that enter an arm visited earlier in
    the trial; NaN without laps."""
    laps = lap_matrix(sequences)
    r, _, is_lap = revisit_terms(laps, np.zeros(N_ARMS))
    return float(r[is_lap].mean()) if is_lap.any() else float("nan")


def memory_statistic(
    sequences: Sequence[Sequence[int]], n_permutations: int = N_PERMUTATIONS, seed: int = 0
) -> dict[str, float | int | list[float]]:
    """The observed revisit probability, the memoryless null, their difference and its one-sided
    permutation p-value (see the module docstring); NaN where there are no laps."""
    if n_permutations < 1:
        raise ValueError(f"n_permutations must be at least 1, got {n_permutations}")
    laps = lap_matrix(sequences)
    entry = laps >= 0
    n_laps = int(entry[:, 1:].sum())
    out: dict[str, float | int | list[float]] = {
        "observed": float("nan"),
        "null_mean": float("nan"),
        "excess": float("nan"),
        "p_permutation": float("nan"),
        "n_laps": n_laps,
        "n_trials": len(sequences),
        "n_permutations": n_permutations,
        "arm_frequencies": [float("nan")] * N_ARMS,
        "observed_ci95": [float("nan")] * 2,
        "excess_ci95": [float("nan")] * 2,
    }
    if n_laps == 0:
        return out
    p = arm_frequencies(sequences)
    r, q, is_lap = revisit_terms(laps, p)
    observed, null_mean = float(r[is_lap].mean()), float(q[is_lap].mean())
    excess = observed - null_mean

    rng = np.random.default_rng(seed)
    pooled = laps[entry]
    order = rng.random((n_permutations, pooled.size)).argsort(axis=1)
    dealt = np.full((n_permutations, *laps.shape), -1, np.int64)
    dealt[:, entry] = pooled[order]
    r_perm, q_perm, _ = revisit_terms(dealt, p)
    # every permutation keeps the trials' lap counts, so the same entries are laps
    excess_perm = r_perm[:, is_lap].mean(axis=1) - q_perm[:, is_lap].mean(axis=1)
    # a tolerance for permutations whose excess equals the observed one up to rounding
    at_most = int((excess_perm <= excess + 1e-12).sum())
    out.update(
        observed=observed,
        null_mean=null_mean,
        excess=excess,
        p_permutation=(1 + at_most) / (1 + n_permutations),
        arm_frequencies=[float(v) for v in p],
        observed_ci95=bootstrap_ci((r & is_lap).sum(axis=1), is_lap.sum(axis=1), seed=seed),
        excess_ci95=excess_interval(r, q, is_lap, seed),
    )
    return out


def memory_verdict(m: Mapping[str, Any]) -> str:
    """A memory statistic in words: the two probabilities, p and what they say."""
    if not m["n_laps"]:
        return "no lap after a first reward entry: memory untestable"
    says = "memory of visited arms" if m["p_permutation"] < ALPHA else "no evidence of memory"
    return (
        f"revisits {m['observed']:.2f} vs memoryless null {m['null_mean']:.2f}, "
        f"p = {m['p_permutation']:.3f}: {says}"
    )


# --- the paired test against the state-reset twin ------------------------------------------


def revisit_rate(sequence: Sequence[int]) -> float:
    """One trial's revisits per lap (entries after the first whose arm was entered before);
    0 for a trial with no lap, which has no chance to revisit."""
    laps = len(sequence) - 1
    return (len(sequence) - len(set(sequence))) / laps if laps > 0 else 0.0


def paired_memory_test(
    agent_sequences: Sequence[Sequence[int]],
    twin_sequences: Sequence[Sequence[int]],
    agent_fitness: Sequence[float],
    twin_fitness: Sequence[float],
    seed: int = 0,
) -> dict[str, Any]:
    """The agent against its state-reset twin, trial for trial on the same seeds.

    Per pair: the twin's revisit rate less the agent's (memory: the agent revisits less) and the
    agent's fitness less the twin's (memory: the agent scores more). ``p_paired`` is the
    one-sided sign-flip p of the mean revisit difference (`intervals.sign_flip_p`), the memory
    test; ``p_paired_fitness`` the same for fitness; each mean difference has a bootstrap 95 %
    interval over pairs. A network whose state carries nothing from lap to lap has a twin that
    behaves as it does, and its differences centre on zero."""
    n = len(agent_sequences)
    if not n == len(twin_sequences) == len(agent_fitness) == len(twin_fitness):
        raise ValueError("the agent and its twin need the same trials, one outcome each")
    revisit = np.array(
        [
            revisit_rate(t) - revisit_rate(a)
            for a, t in zip(agent_sequences, twin_sequences, strict=True)
        ]
    )
    fitness = np.asarray(agent_fitness, float) - np.asarray(twin_fitness, float)

    def mean(x: np.ndarray) -> float:
        return float(x.mean()) if x.size else float("nan")

    return {
        "n_pairs": n,
        "revisit_rate_agent": mean(np.array([revisit_rate(a) for a in agent_sequences])),
        "revisit_rate_twin": mean(np.array([revisit_rate(t) for t in twin_sequences])),
        "revisit_difference_mean": mean(revisit),
        "revisit_difference_ci95": bootstrap_ci(revisit, seed=seed),
        "p_paired": sign_flip_p(revisit, seed=seed),
        "fitness_difference_mean": mean(fitness),
        "fitness_difference_ci95": bootstrap_ci(fitness, seed=seed),
        "p_paired_fitness": sign_flip_p(fitness, seed=seed),
        "identical_pairs": int(
            sum(a == t for a, t in zip(agent_sequences, twin_sequences, strict=True)) if n else 0
        ),
    }


def excluded_memory(test: Mapping[str, Any]) -> float:
    """The smallest memory the paired test rules out, in revisits per lap saved against the
    reset twin: the upper end of the difference's 95 % interval (0 at least). A network that
    saves more than this lies outside the interval; one that saves less may go unseen."""
    return max(0.0, float(test["revisit_difference_ci95"][1]))


def paired_verdict(test: Mapping[str, Any], p_adjusted: float | None = None) -> str:
    """The paired test in words: the revisit rates, the difference's interval and p."""
    if not test["n_pairs"]:
        return "no paired trials: memory untestable"
    p = test["p_paired"] if p_adjusted is None else p_adjusted
    low, high = test["revisit_difference_ci95"]
    says = (
        "the network carries memory"
        if p < ALPHA
        else "no evidence that the network carries memory, none saving more than "
        f"{excluded_memory(test):.2f} revisits per lap"
    )
    which = "Holm-adjusted p" if p_adjusted is not None else "p"
    return (
        f"revisits {test['revisit_rate_agent']:.2f} vs {test['revisit_rate_twin']:.2f} with the "
        f"state reset at every lap (difference {test['revisit_difference_mean']:.2f}, 95 % CI "
        f"{low:.2f} to {high:.2f}), {which} = {p:.3f}: {says}"
    )


# --- a null that conditions on the previous arm ----------------------------------------------


def transition_frequencies(sequences: Sequence[Sequence[int]]) -> np.ndarray:
    """(4, 4) P(next arm | previous arm) from consecutive entries pooled over trials; a previous
    arm never followed by another takes the pooled arm frequencies."""
    counts = np.zeros((N_ARMS, N_ARMS))
    for s in sequences:
        for a, b in pairwise(s):
            counts[a - 1, b - 1] += 1
    marginal = arm_frequencies(sequences)
    rows = counts.sum(axis=1, keepdims=True)
    return np.where(rows > 0, counts / np.maximum(rows, 1), marginal)


def markov_null_statistic(sequences: Sequence[Sequence[int]]) -> dict[str, Any]:
    """Revisits against a memoryless chooser that conditions on the previous arm: lap j's null
    revisit probability is the sum, over the arms visited before it, of P(arm | arm at j - 1)
    (`transition_frequencies`). A robot whose body alternates sides, and so rarely revisits
    without any memory, is no longer read as remembering. Each term depends only on the laps
    before it, so sum(revisit - q) is a martingale under this null whatever ends a trial: z is
    that sum over sqrt(sum q (1 - q)) and p = Phi(z), one-sided (memory: fewer revisits)."""
    out: dict[str, Any] = {
        "observed": float("nan"),
        "null_mean": float("nan"),
        "excess": float("nan"),
        "excess_ci95": [float("nan")] * 2,
        "z": float("nan"),
        "p_markov": float("nan"),
        "n_laps": 0,
    }
    laps = lap_matrix(sequences)
    if laps.size == 0 or not (laps[:, 1:] >= 0).any():
        return out
    p = transition_frequencies(sequences)
    r, before = revisits(laps)
    previous = np.concatenate([np.full((len(laps), 1), -1), laps[:, :-1]], axis=1)
    is_lap = (laps >= 0) & (previous >= 0)
    q = np.where(is_lap, (before * p[np.maximum(previous, 0)]).sum(axis=-1), 0.0)
    observed, null_mean = float(r[is_lap].mean()), float(q[is_lap].mean())
    var = float((q[is_lap] * (1 - q[is_lap])).sum())
    z = (
        (float(r[is_lap].sum()) - float(q[is_lap].sum())) / np.sqrt(var)
        if var > 0
        else float("nan")
    )
    out.update(
        observed=observed,
        null_mean=null_mean,
        excess=observed - null_mean,
        excess_ci95=excess_interval(r, q, is_lap),
        z=float(z),
        p_markov=float(norm.cdf(z)) if np.isfinite(z) else float("nan"),
        n_laps=int(is_lap.sum()),
    )
    return out
