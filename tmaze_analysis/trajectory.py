"""Trajectory-dependent (route) coding on the named segments (docs/design.md §10.2, paper Table 2).

A lap runs from one `lap_start` event to the next (or to the end of the trial); its route is
the arm of its first reward event. Laps without a reward (a trial that timed out mid-lap) have
no route and are left out. On seg1, seg3-1 and seg3-2 the route is the one about to be taken
(prospective); on seg8-1 and seg8-2 it is the one just taken (retrospective); both are the same
lap's route, because a lap passes its reward between the two.

Per agent and segment, the reference of route r is the mean over the agent's training laps of
route r of each lap's segment bins x neurons mean-activity matrix. A test lap is assigned the
route whose reference is nearest: the Euclidean distance between the lap's and the reference's
activity vector of each segment bin both visited, averaged over those bins (averaging, not
concatenating, because a lap need not visit every bin of the segment). Ties go to the lower
route; only routes with a reference can be predicted.

"Bins off" (the paper gives no formula): for each segment bin the test lap visited, the
distance in bins (`Maze.bin_distance`) between it and the bin of the predicted route's
reference whose activity is nearest, averaged over the lap's bins, then over laps. It measures
how well the route's reference also places the robot along the segment.

Chance is 1 / (routes possible on the segment) as in the paper; the one-sample t-test of
per-lap correctness (1 or 0) against it is one-sided (greater), the paper's question being
whether the code is above chance. That null ignores that agents take routes with unequal
frequencies, so beside it:

- `majority_percent`: the accuracy of always answering the agent's most frequent training route;
- `balanced_accuracy` (in percent, like the other rates): the mean over routes of the share of
  that route's test laps decoded as it, which a decoder blind to the route cannot raise above
  100 / k by favouring the frequent route;
- `p_permutation`: the share of label permutations whose balanced accuracy reaches the observed
  one, (1 + count) / (1 + N), N = 2000 permutations of the test laps' route labels within each
  agent (each agent has its own references and route frequencies), from a fixed seed. Permuting
  the test labels keeps the decoder and its predictions, so it asks whether the predictions
  depend on the lap's route at all, and it needs no references rebuilt per permutation;
- `n_laps_per_route`: the decoded test laps of each route. `coded` is whether p_permutation is
  below 0.05, and None ("too few laps") when a route of the segment has fewer than 5 test laps.

Controls (`controls`): the same decoding of other activity sources of the same laps, each with
`p_rnn_beyond`, the one-sided paired permutation p (`permutation`, test trials swapped) that the
evolved network's balanced accuracy exceeds the control's.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats

from tmaze_analysis.decoding import (
    Trial,
    bin_activity_matrix,
    mean_or_nan,
    nearest_rows,
    reference_matrix,
    split_train_test,
    visited_rows,
)
from tmaze_analysis.intervals import bootstrap_ci, class_rate_ci, holm
from tmaze_analysis.permutation import mean_class_rate, paired_swap_p
from tmaze_sim.maze import DEFAULT_MAZE, Maze

# Routes that pass each segment, and whether the segment lies before (prospective) or after
# (retrospective) the reward: a fact of the maze's one-way flow (docs/design.md §5).
SEGMENT_ROUTES: dict[str, tuple[int, ...]] = {
    "seg1": (1, 2, 3, 4),
    "seg3-1": (1, 2),
    "seg3-2": (3, 4),
    "seg8-1": (1, 2),
    "seg8-2": (3, 4),
}
SEGMENT_KIND: dict[str, str] = {
    "seg1": "prospective",
    "seg3-1": "prospective",
    "seg3-2": "prospective",
    "seg8-1": "retrospective",
    "seg8-2": "retrospective",
}
SIGNIFICANCE = 0.05
N_PERMUTATIONS = 2000
PERMUTATION_SEED = 0
MIN_TEST_LAPS_PER_ROUTE = 5


@dataclass(frozen=True)
class Lap:
    """Steps [start, stop) of one lap and its route (None when it earned no reward)."""

    start: int
    stop: int
    route: int | None


def event_steps(trial: Trial, name: str) -> list[int]:
    """Steps of a trial's events of one kind, in order."""
    return sorted(int(e["step"]) for e in trial.events if e["event"] == name)


def trial_laps(trial: Trial) -> list[Lap]:
    """The laps of a trial, each with the arm of its first reward as route."""
    starts = event_steps(trial, "lap_start")
    stops = [*starts[1:], len(trial.bin)] if starts else []
    rewards = sorted(
        (int(e["step"]), int(e["arm"])) for e in trial.events if e["event"] == "reward"
    )
    laps = []
    for start, stop in zip(starts, stops, strict=True):
        arms = [arm for step, arm in rewards if start <= step < stop]
        laps.append(Lap(start, stop, arms[0] if arms else None))
    return laps


@dataclass(frozen=True)
class LapMatrix:
    """A lap's route, its bins x neurons mean-activity matrix over the whole maze and the index
    of its trial in the sequence it came from."""

    route: int
    matrix: np.ndarray
    trial: int


def lap_matrices(trials: Sequence[Trial], n_bins: int) -> list[LapMatrix]:
    """The activity matrix of every lap with a route, over a sequence of trials."""
    out = []
    for i, trial in enumerate(trials):
        for lap in trial_laps(trial):
            if lap.route is not None:
                window = slice(lap.start, lap.stop)
                m = bin_activity_matrix(trial.bin[window], trial.activity[window], n_bins)
                out.append(LapMatrix(lap.route, m, i))
    return out


def route_references(
    laps: Sequence[LapMatrix], segment_bins: np.ndarray, routes: Sequence[int]
) -> dict[int, np.ndarray]:
    """Per route, the mean segment matrix of the training laps of that route that visited it."""
    refs = {}
    for r in routes:
        mats = [lm.matrix[segment_bins] for lm in laps if lm.route == r]
        mats = [m for m in mats if visited_rows(m).size]
        if mats:
            refs[r] = reference_matrix(mats)
    return refs


def mean_row_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Euclidean distance between rows of a and b, averaged over rows visited in both."""
    both = np.intersect1d(visited_rows(a), visited_rows(b))
    return float(np.linalg.norm(a[both] - b[both], axis=1).mean()) if both.size else np.inf


def predict_route(segment_matrix: np.ndarray, refs: Mapping[int, np.ndarray]) -> int | None:
    """The route whose reference is nearest to a lap's segment matrix; None if none overlaps."""
    distances = {r: mean_row_distance(segment_matrix, ref) for r, ref in sorted(refs.items())}
    best = min(distances, key=distances.__getitem__, default=None)
    return None if best is None or not np.isfinite(distances[best]) else best


def bins_off(
    segment_matrix: np.ndarray, ref: np.ndarray, segment_bins: np.ndarray, maze: Maze
) -> float:
    """Mean distance (bins) from each visited segment bin to the reference's best-matching bin."""
    visited = visited_rows(segment_matrix)
    matched = nearest_rows(segment_matrix[visited], ref)
    return float(maze.bin_distance(segment_bins[visited], segment_bins[matched]).mean())


@dataclass(frozen=True)
class LapPrediction:
    """The outcome of decoding the route of one test lap on one segment."""

    agent: str
    trial: int  # index among the agent's test trials
    route: int
    predicted: int
    bins_off: float
    majority: int | None  # the agent's most frequent training route with a reference


def segment_predictions(
    agent: str,
    train: Sequence[LapMatrix],
    test: Sequence[LapMatrix],
    segment: str,
    maze: Maze,
) -> tuple[list[LapPrediction], int]:
    """Predictions for an agent's test laps on one segment, and how many could not be decoded."""
    seg_bins = maze.segment_bins[segment]
    routes = SEGMENT_ROUTES[segment]
    refs = route_references(train, seg_bins, routes)
    counts = {r: sum(lm.route == r for lm in train) for r in refs}
    majority = max(counts, key=counts.__getitem__, default=None)
    out, undecodable = [], 0
    for lm in test:
        m = lm.matrix[seg_bins]
        if lm.route not in routes or not visited_rows(m).size:
            continue
        predicted = predict_route(m, refs)
        if predicted is None:
            undecodable += 1
            continue
        off = bins_off(m, refs[predicted], seg_bins, maze)
        out.append(LapPrediction(agent, lm.trial, lm.route, predicted, off, majority))
    return out, undecodable


def ttest_above_chance(correct: np.ndarray, chance: float) -> tuple[float, float]:
    """One-sided one-sample t-test of per-lap correctness against chance: (t, p).

    Constant correctness gives t = +-inf (p 0 or 1) or NaN when it equals chance, as scipy
    does; fewer than two laps give NaN.
    """
    if len(correct) < 2:
        return float("nan"), float("nan")
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        # zero-variance samples (every lap right) are legitimate here, not a precision problem
        warnings.simplefilter("ignore", RuntimeWarning)
        res = stats.ttest_1samp(correct, chance, alternative="greater")
    return float(res.statistic), float(res.pvalue)


def route_hits(
    true: np.ndarray, predicted: np.ndarray, routes: Sequence[int]
) -> tuple[np.ndarray, np.ndarray]:
    """(..., k) laps of each route predicted as it, and (..., k) laps of each route.

    `true` may carry leading axes (one row per permutation); `predicted` is broadcast against it.
    """
    routes_ = np.asarray(routes)[:, None]
    is_route = np.asarray(true)[..., None, :] == routes_  # (..., k, n)
    hits = (is_route & (np.asarray(predicted) == routes_)).sum(axis=-1)
    return hits, is_route.sum(axis=-1)


def balanced_accuracy(true: np.ndarray, predicted: np.ndarray, routes: Sequence[int]) -> np.ndarray:
    """Mean per-route recall over the routes that have laps (...,); NaN without laps."""
    return mean_class_rate(*route_hits(true, predicted, routes))


def permuted_within(
    labels: np.ndarray, groups: np.ndarray, n: int, rng: np.random.Generator
) -> np.ndarray:
    """(n, len(labels)) copies of `labels`, each shuffled independently within every group."""
    out = np.tile(labels, (n, 1))
    for g in np.unique(groups):
        idx = np.flatnonzero(groups == g)
        out[:, idx] = rng.permuted(out[:, idx], axis=1)
    return out


def permutation_p_value(
    true: np.ndarray,
    predicted: np.ndarray,
    groups: np.ndarray,
    routes: Sequence[int],
    n_permutations: int = N_PERMUTATIONS,
    seed: int = PERMUTATION_SEED,
) -> float:
    """P(balanced accuracy >= observed) under permutations of `true` within groups.

    (1 + count) / (1 + n_permutations), so never 0; NaN without laps.
    """
    true, predicted = np.asarray(true), np.asarray(predicted)
    if not len(true):
        return float("nan")
    observed = balanced_accuracy(true, predicted, routes)
    shuffled = permuted_within(
        true, np.asarray(groups), n_permutations, np.random.default_rng(seed)
    )
    # a tolerance, so that a permutation equal to the observed labelling counts despite rounding
    reached = np.count_nonzero(balanced_accuracy(shuffled, predicted, routes) >= observed - 1e-12)
    return (1 + reached) / (1 + n_permutations)


def confusion(preds: Sequence[LapPrediction], routes: Sequence[int]) -> list[list[int]]:
    """Counts of laps by true route (rows) and predicted route (columns)."""
    index = {r: i for i, r in enumerate(routes)}
    table = np.zeros((len(routes), len(routes)), np.int64)
    for p in preds:
        table[index[p.route], index[p.predicted]] += 1
    return table.tolist()


def unit_route_hits(
    preds: Sequence[LapPrediction],
    routes: Sequence[int],
    units: Sequence[tuple[str, int]] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(U, k) laps of each route decoded right and (U, k) laps of each route, one row per test
    trial (agent, trial): those of `units` in order, else each one with a prediction (the units
    the intervals resample)."""
    units = sorted({(p.agent, p.trial) for p in preds}) if units is None else units
    row = {u: i for i, u in enumerate(units)}
    index = {r: i for i, r in enumerate(routes)}
    hits = np.zeros((len(units), len(routes)), np.int64)
    n = np.zeros_like(hits)
    for p in preds:
        n[row[p.agent, p.trial], index[p.route]] += 1
        hits[row[p.agent, p.trial], index[p.route]] += p.predicted == p.route
    return hits, n


def unit_mean_ci(preds: Sequence[LapPrediction], values: Sequence[float]) -> list[float]:
    """Bootstrap 95 % interval of the mean of per-lap values, test trials resampled."""
    units = sorted({(p.agent, p.trial) for p in preds})
    row = {u: i for i, u in enumerate(units)}
    sums, counts = np.zeros(len(units)), np.zeros(len(units))
    for p, v in zip(preds, values, strict=True):
        sums[row[p.agent, p.trial]] += v
        counts[row[p.agent, p.trial]] += 1
    return bootstrap_ci(sums, counts)


def summarise_segment(preds: Sequence[LapPrediction], routes: Sequence[int]) -> dict[str, Any]:
    """Correctness, balanced accuracy, baselines and tests over a set of lap predictions."""
    true = np.array([p.route for p in preds], np.int64)
    predicted = np.array([p.predicted for p in preds], np.int64)
    groups = np.array([p.agent for p in preds], object)
    correct = (true == predicted).astype(float)
    chance = 1 / len(routes)
    t, p = ttest_above_chance(correct, chance)
    per_route = {str(r): int(np.count_nonzero(true == r)) for r in routes}
    p_perm = permutation_p_value(true, predicted, groups, routes)
    enough = min(per_route.values()) >= MIN_TEST_LAPS_PER_ROUTE
    hits, n = unit_route_hits(preds, routes)
    return {
        "correct_percent": 100 * mean_or_nan(correct),
        "correct_percent_ci95": [100 * v for v in bootstrap_ci(hits.sum(axis=1), n.sum(axis=1))],
        "balanced_accuracy": 100 * float(balanced_accuracy(true, predicted, routes)),
        "balanced_accuracy_ci95": [100 * v for v in class_rate_ci(hits, n)],
        "bins_off": mean_or_nan(np.array([p.bins_off for p in preds])),
        "bins_off_ci95": unit_mean_ci(preds, [p.bins_off for p in preds]),
        "chance_percent": 100 * chance,
        "majority_percent": 100 * mean_or_nan(np.array([q.majority == q.route for q in preds])),
        "n_laps": len(preds),
        "n_laps_per_route": per_route,
        "p_permutation": p_perm,
        "enough_laps": enough,
        "coded": bool(p_perm < SIGNIFICANCE) if enough else None,
        "t": t,
        "p": p,
        "above_chance": bool(p < SIGNIFICANCE),
        "confusion": confusion(preds, routes),
    }


PerAgent = dict[str, tuple[list[LapPrediction], int]]  # {agent: (predictions, undecodable)}


def segment_predictions_by_agent(
    trials_by_agent: Mapping[str, Sequence[Trial]], n_train: int, maze: Maze
) -> dict[str, PerAgent]:
    """{segment: {agent: (test-lap predictions, laps that could not be decoded)}}."""
    n_bins = len(maze.bin_centers)
    laps = {}
    for agent, trials in trials_by_agent.items():
        train, test = split_train_test(trials, n_train)
        laps[agent] = (lap_matrices(train, n_bins), lap_matrices(test, n_bins))
    return {
        segment: {a: segment_predictions(a, tr, te, segment, maze) for a, (tr, te) in laps.items()}
        for segment in SEGMENT_ROUTES
    }


def segment_result(per_agent: PerAgent, segment: str) -> dict[str, Any]:
    """The pooled summary of a segment, its undecodable laps and the per-agent summaries."""
    routes = SEGMENT_ROUTES[segment]
    pooled = [p for preds, _ in per_agent.values() for p in preds]
    return {
        "kind": SEGMENT_KIND[segment],
        "routes": list(routes),
        **summarise_segment(pooled, routes),
        "n_undecodable": sum(n for _, n in per_agent.values()),
        "agents": {a: summarise_segment(preds, routes) for a, (preds, _) in per_agent.items()},
    }


def trial_route_hits(
    per_agent: PerAgent, n_test: Mapping[str, int], routes: Sequence[int]
) -> tuple[np.ndarray, np.ndarray]:
    """(U, k) laps of each route decoded right and (U, k) laps of each route, per test trial
    (agents in `n_test`'s order, every test trial, with laps or not), the units of the paired
    permutation test."""
    units = [(a, i) for a, n in n_test.items() for i in range(n)]
    preds = [p for predictions, _ in per_agent.values() for p in predictions]
    return unit_route_hits(preds, routes, units)


def trajectory_coding(
    trials_by_agent: Mapping[str, Sequence[Trial]],
    n_train: int = 15,
    maze: Maze = DEFAULT_MAZE,
    controls: Mapping[str, Mapping[str, Sequence[Trial]]] | None = None,
) -> dict[str, Any]:
    """Route decoding per segment, pooled over agents' test laps, with per-agent breakdowns.

    References are built per agent (each agent has its own network), predictions pooled. With
    `controls` ({name: {agent: trials}}, the same trials with another activity), each segment's
    "controls" holds each one's decoding of the segment and `p_rnn_beyond`.
    """
    ours = segment_predictions_by_agent(trials_by_agent, n_train, maze)
    out = {segment: segment_result(per_agent, segment) for segment, per_agent in ours.items()}
    n_test = {a: len(trials) - n_train for a, trials in trials_by_agent.items()}
    for name, source in (controls or {}).items():
        theirs = segment_predictions_by_agent(source, n_train, maze)
        for segment, routes in SEGMENT_ROUTES.items():
            ours_hits = trial_route_hits(ours[segment], n_test, routes)
            their_hits = trial_route_hits(theirs[segment], n_test, routes)
            out[segment].setdefault("controls", {})[name] = {
                **segment_result(theirs[segment], segment),
                "p_rnn_beyond": paired_swap_p(*ours_hits, *their_hits),
            }
    holm_across_segments(out)
    return out


def holm_across_segments(out: Mapping[str, dict[str, Any]]) -> None:
    """Holm-adjust the label-permutation p of every segment x source (the network and each
    control) as one family, and each control's `p_rnn_beyond` across segments x controls as
    another; written beside each p as `..._holm`."""
    sources = [(seg, r) for seg, r in out.items()]
    sources += [(seg, c) for seg, r in out.items() for c in r.get("controls", {}).values()]
    for (_, r), p in zip(sources, holm([r["p_permutation"] for _, r in sources]), strict=True):
        r["p_permutation_holm"] = p
    beyond = [c for r in out.values() for c in r.get("controls", {}).values()]
    for c, p in zip(beyond, holm([c["p_rnn_beyond"] for c in beyond]), strict=True):
        c["p_rnn_beyond_holm"] = p
