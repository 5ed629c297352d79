"""Ablations: shuffle one sensor group's inputs, or one weight matrix's entries (the paper's
seven conditions), and two of ours that test the hard-wired reflex: `proximity_reflex` shuffles
the proximity values for the reflex too, `reflex_off` removes the reflex.

Shuffling keeps a group's values (their distribution) and destroys which value is where. Every
batch row has its own numpy Generator, seeded from (ablation seed, trial seed), so a row's
shuffles never depend on which other rows share the batch: the evaluator's row n and a ROS run of
the same trial draw the same permutations.
"""

from __future__ import annotations

from collections.abc import Sequence
from enum import StrEnum
from typing import TYPE_CHECKING

import numpy as np

from tmaze_controller.genome import N_INPUTS, N_NEURONS
from tmaze_sim.robot import N_ACCEL, N_IR

if TYPE_CHECKING:  # the network compiles kernels: the command line's parser reads Ablation
    from tmaze_controller.network import RNNWeights
from tmaze_sim.errors import UserError


class Ablation(StrEnum):
    """What is shuffled at every control step."""

    NONE = "none"
    PROXIMITY = "proximity"
    ACCELEROMETER = "accelerometer"
    VISION = "vision"
    INPUT_WEIGHTS = "input_weights"
    RECURRENT_WEIGHTS = "recurrent_weights"
    OUTPUT_WEIGHTS = "output_weights"
    PROXIMITY_REFLEX = "proximity_reflex"
    REFLEX_OFF = "reflex_off"


# Columns of the 91-value input x (in the order of docs/design.md §6.1).
_PROXIMITY = slice(0, N_IR)
_ACCELEROMETER = slice(N_IR, N_IR + N_ACCEL)
SENSOR_GROUPS = {
    Ablation.PROXIMITY: _PROXIMITY,
    Ablation.PROXIMITY_REFLEX: _PROXIMITY,
    Ablation.ACCELEROMETER: _ACCELEROMETER,
    Ablation.VISION: slice(_ACCELEROMETER.stop, N_INPUTS),
}
WEIGHT_ABLATIONS = (Ablation.INPUT_WEIGHTS, Ablation.RECURRENT_WEIGHTS, Ablation.OUTPUT_WEIGHTS)
_OFF_DIAGONAL = ~np.eye(N_NEURONS, dtype=bool)


def parse_ablation(value: str | Ablation) -> Ablation:
    """The Ablation named by `value`, or a ValueError listing the valid names."""
    try:
        return Ablation(value)
    except ValueError:
        names = ", ".join(a.value for a in Ablation)
        raise UserError(f"unknown ablation {value!r}; expected one of {names}") from None


def ablation_rngs(ablation_seed: int, trial_seeds: Sequence[int]) -> list[np.random.Generator]:
    """One Generator per batch row, seeded from (ablation_seed, that row's trial seed)."""
    seeds = [int(ablation_seed), *(int(s) for s in trial_seeds)]
    if min(seeds) < 0:
        raise UserError(f"ablation and trial seeds must be non-negative, got {seeds}")
    return [np.random.default_rng([seeds[0], s]) for s in seeds[1:]]


def _check_rngs(rngs: Sequence[np.random.Generator], rows: int) -> None:
    """Refuse a generator list that does not give every row exactly one generator."""
    if len(rngs) != rows:
        raise ValueError(f"need one random generator per row ({rows}), got {len(rngs)}")


def apply_input_ablation(
    x: np.ndarray, ablation: Ablation, rngs: Sequence[np.random.Generator]
) -> np.ndarray:
    """x (N, 91) with, per row, the values of the ablated sensor group permuted.

    Returns `x` itself for an ablation that is not a sensor group; never modifies `x`.
    """
    group = SENSOR_GROUPS.get(Ablation(ablation))
    if group is None:
        return x
    _check_rngs(rngs, len(x))
    out = np.array(x, dtype=np.float64)
    for row, rng in zip(out, rngs, strict=True):
        row[group] = rng.permutation(row[group])
    return out


def _shuffle_rows(
    matrices: np.ndarray, rngs: Sequence[np.random.Generator], mask: np.ndarray | None = None
) -> None:
    """Permute, in place, each row's entries of (N, a, b) matrices (only those under `mask`)."""
    for matrix, rng in zip(matrices, rngs, strict=True):
        if mask is None:
            matrix[...] = rng.permutation(matrix.ravel()).reshape(matrix.shape)
        else:
            matrix[mask] = rng.permutation(matrix[mask])


def apply_weight_ablation(
    weights: RNNWeights, ablation: Ablation, rngs: Sequence[np.random.Generator]
) -> RNNWeights:
    """Weights with, per batch row, the entries of the ablated matrix permuted.

    input_weights shuffles all of W_xr, output_weights all of W_ry, recurrent_weights the
    off-diagonal entries of W_rr (the diagonal is unused and stays zero). Rows sharing a genome
    get independent shuffles, so the result has one genome per row. Returns `weights` itself for
    an ablation that is not a weight matrix; never modifies `weights`.
    """
    ablation = Ablation(ablation)
    if ablation not in WEIGHT_ABLATIONS:
        return weights
    _check_rngs(rngs, weights.n_rows)
    # np.repeat copies: one writable matrix per row for the in-place shuffles below.
    t = weights.rows_per_genome
    w_xr, w_rr, w_ry = (np.repeat(w, t, axis=0) for w in (weights.w_xr, weights.w_rr, weights.w_ry))
    if ablation is Ablation.INPUT_WEIGHTS:
        _shuffle_rows(w_xr, rngs)
    elif ablation is Ablation.RECURRENT_WEIGHTS:
        _shuffle_rows(w_rr, rngs, _OFF_DIAGONAL)
    else:
        _shuffle_rows(w_ry, rngs)
    return type(weights)(w_xr, w_rr, w_ry)
