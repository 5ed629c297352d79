"""Intervals, paired tests and multiple-comparison corrections shared by the analyses.

- ``bootstrap_ci``: a percentile bootstrap 95 % interval of a statistic of units (trials),
  resampling the units with replacement; the statistic is a ratio of per-unit sums, so a mean
  over trials and a mean over pooled predictions are both written as one;
- ``sign_flip_p``: the one-sided paired permutation p of per-pair differences (each pair's sign
  flipped at random), exact on zero differences: all-zero pairs give p = 1;
- ``holm``: Holm's step-down adjustment of a family of p-values.

Every resampling draws from a generator seeded with a fixed seed, so a result file is a function
of its inputs.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

N_BOOTSTRAP = 2000
N_FLIPS = 10_000
CONFIDENCE = 0.95


def bootstrap_ci(
    numerator: Sequence[float] | np.ndarray,
    denominator: Sequence[float] | np.ndarray | None = None,
    *,
    n_boot: int = N_BOOTSTRAP,
    seed: int = 0,
    confidence: float = CONFIDENCE,
) -> list[float]:
    """[low, high] percentile interval of sum(numerator) / sum(denominator) over units
    resampled with replacement (denominator 1 per unit: the mean); [NaN, NaN] without a unit
    or where a resample has no denominator at all."""
    num = np.asarray(numerator, float)
    den = np.ones_like(num) if denominator is None else np.asarray(denominator, float)
    if num.shape != den.shape or num.ndim != 1:
        raise ValueError(
            f"numerator and denominator must be equal 1-d, got {num.shape}, {den.shape}"
        )
    keep = np.isfinite(num) & np.isfinite(den)
    num, den = num[keep], den[keep]
    if num.size == 0:
        return [float("nan"), float("nan")]
    sums = resample_sums(np.stack([num, den], axis=1), n_boot, seed)
    if (sums[:, 1] == 0).any():
        return [float("nan"), float("nan")]
    return percentile_interval(sums[:, 0] / sums[:, 1], confidence)


def sign_flip_p(
    differences: Sequence[float] | np.ndarray, *, n_flips: int = N_FLIPS, seed: int = 0
) -> float:
    """One-sided p that the mean paired difference is above 0: the share of random sign flips
    (the observed signs counted as one of them) whose mean is at least the observed mean;
    NaN without a pair."""
    d = np.asarray(differences, float)
    d = d[np.isfinite(d)]
    if d.size == 0:
        return float("nan")
    observed = d.mean()
    rng = np.random.default_rng(seed)
    signs = rng.integers(0, 2, size=(n_flips, d.size)) * 2 - 1
    flipped = (signs * d).mean(axis=1)
    # a tolerance for flips whose mean equals the observed one up to rounding
    at_least = int((flipped >= observed - 1e-12).sum())
    return (1 + at_least) / (1 + n_flips)


def holm(p_values: Sequence[float]) -> list[float]:
    """Holm-adjusted p-values, in the input order (NaN stays NaN and is not counted)."""
    p = np.asarray(p_values, float)
    out = np.full(p.shape, np.nan)
    ok = np.flatnonzero(np.isfinite(p))
    order = ok[np.argsort(p[ok], kind="stable")]
    m = len(order)
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * p[i]))
        out[i] = running
    return [float(v) for v in out]


def resample_sums(values: np.ndarray, n_boot: int = N_BOOTSTRAP, seed: int = 0) -> np.ndarray:
    """(n_boot, ...) sums over units (axis 0 of `values`) resampled with replacement."""
    values = np.asarray(values, float)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(values), size=(n_boot, len(values)))
    return values[idx].sum(axis=1)


def percentile_interval(samples: np.ndarray, confidence: float = CONFIDENCE) -> list[float]:
    """[low, high] percentiles of bootstrap samples, NaN ones left out ([NaN, NaN] if all)."""
    samples = np.asarray(samples, float)
    samples = samples[np.isfinite(samples)]
    if samples.size == 0:
        return [float("nan"), float("nan")]
    tail = 100 * (1 - confidence) / 2
    low, high = np.percentile(samples, [tail, 100 - tail])
    return [float(low), float(high)]


def class_rate_ci(hits: np.ndarray, n: np.ndarray, seed: int = 0) -> list[float]:
    """Interval of the mean per-class hit rate (balanced accuracy) from (units, classes) hits
    and counts, units resampled together with all their classes; [NaN, NaN] without units."""
    hits, n = np.asarray(hits, float), np.asarray(n, float)
    if len(hits) == 0:
        return [float("nan"), float("nan")]
    h, c = resample_sums(hits, seed=seed), resample_sums(n, seed=seed)
    with np.errstate(invalid="ignore", divide="ignore"):
        rate = np.where(c > 0, h / c, np.nan)
    has = np.isfinite(rate).any(axis=1)
    mean = np.full(len(rate), np.nan)
    mean[has] = np.nanmean(rate[has], axis=1)
    return percentile_interval(mean)
