"""Spatial decoding of the robot's bin from RNN population activity (docs/design.md §10.1, paper
Methods).

Per trial, a bins x neurons matrix of mean activity; the reference is the mean over the first
`n_train` trials of an agent; every visited bin of a later (test) trial is decoded as the
reference row nearest in Euclidean distance. The error is the distance between the true and the
predicted bin in bin units (`Maze.bin_distance`: Euclidean over grid columns and rows).

Interpretation choices:
- Reference bins never visited in any training trial are NaN rows and cannot be predicted;
  test bins never visited in training are still decoded (they can never be exact) and counted
  in `n_unreferenced`, so a sparse training set lowers the score rather than hiding bins.
- Chance is that of a decoder that picks uniformly among the referenced bins; it is the exact
  expectation of decoding with the reference rows' bin labels permuted at random, computed
  analytically (no random draws): per test bin, P(exact) = 1/K if its bin is referenced, and
  the expected error is the mean distance from its bin to the K referenced bins.
- The majority-bin baseline answers every test bin with the agent's most frequent training bin:
  the bin visited in the most training trials (the decoder's training data hold one row per
  visited bin and trial), ties going to the bin with more training steps, then the lower index.
- Controls (`controls`): the same decoding of other activity sources of the same trials (the
  network's inputs, an unevolved network), beside the evolved network's, each with
  `p_rnn_beyond`, the one-sided paired permutation p (`permutation`, test trials swapped) that
  the evolved network's % exact exceeds the control's.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from typing import Any, Protocol

import numpy as np
from scipy.spatial.distance import cdist

from tmaze_analysis.intervals import N_BOOTSTRAP, bootstrap_ci, holm, percentile_interval
from tmaze_analysis.permutation import paired_swap_p
from tmaze_sim.maze import DEFAULT_MAZE, Maze


class Trial(Protocol):
    """What the analyses read from one recorded trial (a `records.TrialArrays`, duck-typed)."""

    seed: int | None
    bin: np.ndarray  # (T,) analysis bin per control step, -1 off the corridors
    pose: np.ndarray  # (T, 3) x, y, yaw
    activity: np.ndarray  # (T, N) neuron activities, NaN rows where no message was recorded
    events: list[dict[str, Any]]  # each with "event" and "step" (row index)
    reward_sequence: list[int]
    fitness: float | None  # None for an episode without its episode_end event


def bin_activity_matrix(bins: np.ndarray, activity: np.ndarray, n_bins: int) -> np.ndarray:
    """(n_bins, N) mean activity over the steps spent in each bin; NaN rows for unvisited bins.

    Steps off the corridors (bin -1) or without recorded activity (NaN row) are ignored.
    """
    bins = np.asarray(bins)
    activity = np.asarray(activity, float)
    on = (bins >= 0) & np.isfinite(activity).all(axis=1)
    bins, activity = bins[on], activity[on]
    counts = np.bincount(bins, minlength=n_bins).astype(float)
    sums = np.zeros((n_bins, activity.shape[1]))
    np.add.at(sums, bins, activity)
    with np.errstate(invalid="ignore", divide="ignore"):
        return sums / counts[:, None]


def reference_matrix(matrices: Sequence[np.ndarray]) -> np.ndarray:
    """Mean over trials' bin matrices, ignoring unvisited bins (NaN where no trial visited)."""
    with warnings.catch_warnings():
        # all-NaN rows (bins no training trial visited) are expected and stay NaN
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(np.stack(matrices), axis=0)


def visited_rows(matrix: np.ndarray) -> np.ndarray:
    """Indices of the rows of a bin matrix that hold data (not NaN)."""
    return np.flatnonzero(~np.isnan(matrix).any(axis=1))


def nearest_rows(queries: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Index of the visited reference row nearest (Euclidean) to each query row."""
    candidates = visited_rows(reference)
    if candidates.size == 0:
        raise ValueError("the reference has no visited bin")
    return candidates[cdist(queries, reference[candidates]).argmin(axis=1)]


def decode_bins(test_matrix: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """(B,) predicted bin for each visited test bin (nearest reference row), -1 where unvisited."""
    predicted = np.full(len(test_matrix), -1, np.int64)
    visited = visited_rows(test_matrix)
    if visited.size:
        predicted[visited] = nearest_rows(test_matrix[visited], reference)
    return predicted


def trial_matrices(trials: Sequence[Trial], n_bins: int) -> list[np.ndarray]:
    """The bin activity matrix of each trial."""
    return [bin_activity_matrix(t.bin, t.activity, n_bins) for t in trials]


def split_train_test(
    trials: Sequence[Trial], n_train: int
) -> tuple[Sequence[Trial], Sequence[Trial]]:
    """The first `n_train` trials build references, the rest are tested (at least one each)."""
    if not 0 < n_train < len(trials):
        raise ValueError(f"need more than n_train={n_train} trials, got {len(trials)}")
    return trials[:n_train], trials[n_train:]


@dataclass(frozen=True)
class DecodingOutcome:
    """One prediction per (test trial, visited bin), with the chance expectation of each."""

    true: np.ndarray
    predicted: np.ndarray
    chance_exact: np.ndarray
    chance_error: np.ndarray
    referenced: np.ndarray  # whether the true bin was visited in training
    trial: np.ndarray  # index of the prediction's trial among the agent's test trials

    @staticmethod
    def concat(outcomes: Sequence[DecodingOutcome]) -> DecodingOutcome:
        """All outcomes' predictions, in order."""
        names = [f.name for f in fields(DecodingOutcome)]
        return DecodingOutcome(
            **{n: np.concatenate([getattr(o, n) for o in outcomes]) for n in names}
        )


def uniform_chance(
    true: np.ndarray, candidates: np.ndarray, maze: Maze
) -> tuple[np.ndarray, np.ndarray]:
    """P(exact) and expected error of a uniform pick among `candidates`, per true bin."""
    exact = np.isin(true, candidates) / len(candidates)
    error = maze.bin_distance(true[:, None], candidates[None, :]).mean(axis=1)
    return exact, error


def decode_agent(
    trials: Sequence[Trial], n_train: int = 15, maze: Maze = DEFAULT_MAZE
) -> DecodingOutcome:
    """Decode every visited bin of an agent's test trials against its training reference."""
    n_bins = len(maze.bin_centers)
    train, test = split_train_test(trials, n_train)
    reference = reference_matrix(trial_matrices(train, n_bins))
    candidates = visited_rows(reference)
    outcomes = []
    for i, matrix in enumerate(trial_matrices(test, n_bins)):
        predicted = decode_bins(matrix, reference)
        true = np.flatnonzero(predicted >= 0)
        chance_exact, chance_error = uniform_chance(true, candidates, maze)
        outcomes.append(
            DecodingOutcome(
                true,
                predicted[true],
                chance_exact,
                chance_error,
                np.isin(true, candidates),
                np.full(len(true), i),
            )
        )
    return DecodingOutcome.concat(outcomes)


def majority_bin(trials: Sequence[Trial], n_bins: int) -> int:
    """The bin visited in the most trials, ties to the most steps there, then the lowest index."""
    visits = np.zeros(n_bins, np.int64)
    steps = np.zeros(n_bins, np.int64)
    for t in trials:
        on = np.asarray(t.bin)[np.asarray(t.bin) >= 0]
        counts = np.bincount(on, minlength=n_bins)
        visits += counts > 0
        steps += counts
    if not visits.any():
        raise ValueError("no training trial visited a bin")
    return int(np.lexsort((-steps, -visits))[0])


def constant_outcome(decoded: DecodingOutcome, guess: int) -> DecodingOutcome:
    """The same test bins as `decoded`, every one answered with `guess`."""
    return replace(decoded, predicted=np.full_like(decoded.true, guess))


def trial_hits(
    outcomes: Mapping[str, DecodingOutcome], n_test: Mapping[str, int]
) -> tuple[np.ndarray, np.ndarray]:
    """(U, 1) exact predictions and (U, 1) predictions of each test trial, agents in order."""
    hits = [
        np.bincount(o.trial, weights=o.true == o.predicted, minlength=n_test[a])
        for a, o in outcomes.items()
    ]
    n = [np.bincount(o.trial, minlength=n_test[a]) for a, o in outcomes.items()]
    return np.concatenate(hits)[:, None], np.concatenate(n)[:, None]


def per_bin_mean(bins: np.ndarray, values: np.ndarray, n_bins: int) -> np.ndarray:
    """Mean of `values` grouped by bin; NaN for bins without values."""
    counts = np.bincount(bins, minlength=n_bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.bincount(bins, weights=values, minlength=n_bins) / counts


def mean_or_nan(values: np.ndarray) -> float:
    """Mean of an array, NaN (not a warning) when it is empty."""
    return float(np.mean(values)) if len(values) else float("nan")


def bin_average(by_bin: np.ndarray) -> float:
    """The other reading of the paper's "% of the bins": per bin, the share of the test trials
    that visited it in which it was decoded exactly, averaged over bins (NaN: none visited)."""
    seen = np.isfinite(by_bin).sum(axis=0)
    if not seen.any():
        return float("nan")
    return float((np.nansum(by_bin, axis=0)[seen > 0] / seen[seen > 0]).mean())


def bin_average_samples(by_bin: np.ndarray, n_boot: int = N_BOOTSTRAP, seed: int = 0) -> np.ndarray:
    """`bin_average` of (trials, bins) exactness over test trials resampled with replacement."""
    if len(by_bin) == 0:
        return np.zeros(0)
    idx = np.random.default_rng(seed).integers(0, len(by_bin), size=(n_boot, len(by_bin)))
    return np.array([bin_average(by_bin[i]) for i in idx])


def summarise_decoding(outcome: DecodingOutcome, maze: Maze = DEFAULT_MAZE) -> dict[str, Any]:
    """Percent exact (per test trial and bin, and per bin averaged over trials), mean error
    (bins and metres), per-bin mean error, counts and chance; bootstrap 95 % intervals over test
    trials (`outcome.trial` names the units)."""
    n_bins = len(maze.bin_centers)
    error = maze.bin_distance(outcome.true, outcome.predicted)
    error_m = np.linalg.norm(
        maze.bin_centers[outcome.true] - maze.bin_centers[outcome.predicted], axis=1
    )
    trials = (
        np.unique(outcome.trial, return_inverse=True)[1] if len(outcome.trial) else outcome.trial
    )
    n_units = int(trials.max()) + 1 if len(trials) else 0
    exact = (error == 0).astype(float)

    def per_trial(values: np.ndarray) -> np.ndarray:
        return np.bincount(trials, weights=values, minlength=n_units)

    count = per_trial(np.ones_like(exact))
    by_bin = np.full((n_units, n_bins), np.nan)
    by_bin[trials, outcome.true] = exact
    return {
        "percent_exact": 100 * mean_or_nan(exact),
        "percent_exact_ci95": [100 * v for v in bootstrap_ci(per_trial(exact), count)],
        "percent_exact_bin_average": 100 * bin_average(by_bin),
        "percent_exact_bin_average_ci95": [
            100 * v for v in percentile_interval(bin_average_samples(by_bin))
        ],
        "mean_error_bins": mean_or_nan(error),
        "mean_error_bins_ci95": bootstrap_ci(per_trial(error), count),
        "mean_error_m": mean_or_nan(error_m),
        "mean_error_m_ci95": bootstrap_ci(per_trial(error_m), count),
        "chance_percent_exact": 100 * mean_or_nan(outcome.chance_exact),
        "chance_mean_error_bins": mean_or_nan(outcome.chance_error),
        "n_predictions": len(outcome.true),
        "n_unreferenced": int(np.count_nonzero(~outcome.referenced)),
        "n_bins_tested": int(np.unique(outcome.true).size),
        "per_bin_mean_error": per_bin_mean(outcome.true, error, n_bins).tolist(),
        "per_bin_n": np.bincount(outcome.true, minlength=n_bins).tolist(),
    }


def spatial_decoding(
    trials: Sequence[Trial], n_train: int = 15, maze: Maze = DEFAULT_MAZE
) -> dict[str, Any]:
    """Spatial decoding summary of one agent's trials (the first `n_train` are references)."""
    summary = summarise_decoding(decode_agent(trials, n_train, maze), maze)
    return {**summary, "n_train_trials": n_train, "n_test_trials": len(trials) - n_train}


def spatial_decoding_by_agent(
    trials_by_agent: Mapping[str, Sequence[Trial]],
    n_train: int = 15,
    maze: Maze = DEFAULT_MAZE,
    controls: Mapping[str, Mapping[str, Sequence[Trial]]] | None = None,
) -> dict[str, Any]:
    """Per-agent summaries and the pooled one over all agents' test trials (the paper's 25).

    Each agent is decoded against its own reference (its own network); the pooled numbers
    weigh every test prediction equally. With `controls` ({name: {agent: trials}}, the same
    trials with another activity), "controls" holds each one's decoding, the majority-bin
    baseline's and chance's.
    """

    def decode(source: Mapping[str, Sequence[Trial]]) -> dict[str, DecodingOutcome]:
        return {a: decode_agent(trials, n_train, maze) for a, trials in source.items()}

    decoded = decode(trials_by_agent)
    result = pooled_and_agents(decoded, trials_by_agent, n_train, maze)
    if controls is None:
        return result
    n_bins = len(maze.bin_centers)
    others = {name: decode(source) for name, source in controls.items()}
    others["majority"] = {
        a: constant_outcome(o, majority_bin(trials_by_agent[a][:n_train], n_bins))
        for a, o in decoded.items()
    }
    n_test = {a: len(trials) - n_train for a, trials in trials_by_agent.items()}
    ours = trial_hits(decoded, n_test)
    result["controls"] = {}
    for name, outcomes in others.items():
        summary = pooled_and_agents(outcomes, trials_by_agent, n_train, maze)
        result["controls"][name] = {
            **summary["pooled"],
            "agents": summary["agents"],
            "p_rnn_beyond": paired_swap_p(*ours, *trial_hits(outcomes, n_test)),
        }
    adjusted = holm([c["p_rnn_beyond"] for c in result["controls"].values()])
    for c, p in zip(result["controls"].values(), adjusted, strict=True):
        c["p_rnn_beyond_holm"] = p
    result["controls"]["chance"] = {
        "percent_exact": result["pooled"]["chance_percent_exact"],
        "mean_error_bins": result["pooled"]["chance_mean_error_bins"],
    }
    return result


def pooled_and_agents(
    outcomes: Mapping[str, DecodingOutcome],
    trials_by_agent: Mapping[str, Sequence[Trial]],
    n_train: int,
    maze: Maze,
) -> dict[str, Any]:
    """{"pooled": summary over every agent's predictions, "agents": {agent: summary}}."""
    agents = {
        a: {**summarise_decoding(o, maze), "n_test_trials": len(trials_by_agent[a]) - n_train}
        for a, o in outcomes.items()
    }
    # test trials numbered apart across agents, so that the pooled intervals resample trials
    offsets = np.cumsum([0, *(len(trials_by_agent[a]) - n_train for a in outcomes)])
    renumbered = [
        replace(o, trial=o.trial + k) for o, k in zip(outcomes.values(), offsets, strict=False)
    ]
    pooled = summarise_decoding(DecodingOutcome.concat(renumbered), maze)
    n_test = sum(s["n_test_trials"] for s in agents.values())
    return {
        "pooled": {**pooled, "n_test_trials": n_test, "n_train_trials_per_agent": n_train},
        "agents": agents,
    }
