"""Paired permutation test of two decoders of the same test trials (evolved network vs a control).

Each test trial gives, per class (a route, or for place decoding the one class "bin"), how many of
its predictions were right (`hits`) out of how many (`n`) for decoder a and for decoder b. The
statistic is the mean over classes of the pooled hit rate (balanced accuracy; for one class the
plain share right). Under the null that the two decoders are exchangeable, which decoder gave a
trial's predictions is a coin flip: each permutation swaps the whole of a random half of the
trials between a and b. The unit is the trial, not the prediction, because the predictions of
one trial (neighbouring bins, successive laps) are not independent, and a per-prediction swap
would count them as if they were.

p = (1 + count(null >= observed)) / (1 + N), one-sided (a better than b), from a fixed seed.
"""

from __future__ import annotations

import warnings

import numpy as np

N_SWAPS = 2000
SWAP_SEED = 0


def mean_class_rate(hits: np.ndarray, n: np.ndarray) -> np.ndarray:
    """(...,) mean over the last axis of hits / n, classes with n = 0 left out (NaN if all)."""
    with np.errstate(invalid="ignore", divide="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # no prediction at all: NaN
        return np.nanmean(np.where(n > 0, hits / n, np.nan), axis=-1)


def paired_swap_p(
    hits_a: np.ndarray,
    n_a: np.ndarray,
    hits_b: np.ndarray,
    n_b: np.ndarray,
    n_swaps: int = N_SWAPS,
    seed: int = SWAP_SEED,
) -> float:
    """One-sided p that decoder a's mean class rate exceeds b's; arrays (trials, classes).

    NaN when either decoder made no prediction.
    """
    arrays = [np.asarray(x, np.float64) for x in (hits_a, n_a, hits_b, n_b)]
    if len({x.shape for x in arrays}) > 1:
        raise ValueError(f"hits and n need one shape, got {[x.shape for x in arrays]}")
    hits_a, n_a, hits_b, n_b = arrays
    observed = mean_class_rate(hits_a.sum(0), n_a.sum(0)) - mean_class_rate(
        hits_b.sum(0), n_b.sum(0)
    )
    if not np.isfinite(observed):
        return float("nan")
    swap = np.random.default_rng(seed).random((n_swaps, len(hits_a))) < 0.5
    keep = ~swap
    # pooled counts of the relabelled decoders: a' takes b's trials where swapped, b' the rest
    a_hits, a_n = keep @ hits_a + swap @ hits_b, keep @ n_a + swap @ n_b
    b_hits, b_n = hits_a.sum(0) + hits_b.sum(0) - a_hits, n_a.sum(0) + n_b.sum(0) - a_n
    null = mean_class_rate(a_hits, a_n) - mean_class_rate(b_hits, b_n)
    # a tolerance, so that a relabelling equal to the observed one counts despite rounding
    reached = np.count_nonzero(null >= observed - 1e-12)
    return (1 + reached) / (1 + n_swaps)
