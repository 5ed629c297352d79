"""The paper's leaky recurrent network (eq. 1, docs/design.md §6.2), batched over independent rows.

synIn_i(t) = sum_k W_xr[k,i] x_k(t) + sum_{j != i} W_rr[j,i] R_j(t-1)
R_i(t)     = (1 - p) tanh(synIn_i(t)) + p R_i(t-1),   p = LEAK, R(0) = 0
y(t)       = W_ry^T R(t)

Row n of every result depends on row n's inputs and weights only, bit for bit, whatever the batch
size and whatever the other rows hold: the fast evaluator (hundreds of rows) and the ROS node (one
row) must agree exactly. Nor may a result depend on the CPU's instruction set (docs/design.md
§2.2): no BLAS, whose kernels are chosen for the CPU and sum in their own orders (run 0 of
config/agents/paper-2956b1d scores 2.85 instead of its recorded 4.36 here), and no numpy tanh,
whose SIMD code differs from the C library's in the last bit for about a third of inputs. Each
synaptic input is summed term by term in the order of [x, R(t-1)], and tanh is the C library's
(tmaze_sim/libm.py).
"""

from dataclasses import dataclass, field
from numbers import Integral

import numpy as np

from tmaze_controller import kernels
from tmaze_controller.genome import (
    GENOME_LENGTH,
    N_INPUTS,
    N_NEURONS,
    N_OUTPUTS,
    W_RR_SIZE,
    W_XR_SIZE,
    validate_genomes,
)
from tmaze_sim import libm

LEAK = 0.01
# numpy's pairwise sum (of up to 128 terms, as each output's 50 are) keeps this many partial sums
PAIRWISE_LANES = 8


def _read_only(array: np.ndarray) -> np.ndarray:
    """Freeze an array so that the derived matrices below can never go stale."""
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class RNNWeights:
    """Weight matrices of G genomes; batch row n runs genome n // rows_per_genome.

    w_xr (G, 91, 50), w_rr (G, 50, 50) stored with its diagonal zeroed (the j != i exclusion),
    w_ry (G, 50, 2). Rows sharing a genome share its matrices in memory, which keeps the weights
    of a population-sized batch in cache.
    """

    w_xr: np.ndarray
    w_rr: np.ndarray
    w_ry: np.ndarray
    rows_per_genome: int = 1
    w_in: np.ndarray = field(init=False, repr=False)
    w_out: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        """Check shapes, zero W_rr's diagonal and build the matrices rnn_step multiplies by."""
        w_xr = np.array(self.w_xr, dtype=np.float64)
        w_rr = np.array(self.w_rr, dtype=np.float64)
        w_ry = np.array(self.w_ry, dtype=np.float64)
        g = w_xr.shape[0] if w_xr.ndim == 3 else -1
        expected = ((g, N_INPUTS, N_NEURONS), (g, N_NEURONS, N_NEURONS), (g, N_NEURONS, N_OUTPUTS))
        got = (w_xr.shape, w_rr.shape, w_ry.shape)
        if g < 1 or got != expected:
            raise ValueError(f"RNNWeights needs shapes (G,91,50), (G,50,50), (G,50,2); got {got}")
        if not isinstance(self.rows_per_genome, Integral) or self.rows_per_genome < 1:
            raise ValueError(
                f"rows_per_genome must be a positive int, got {self.rows_per_genome!r}"
            )
        w_rr[:, np.arange(N_NEURONS), np.arange(N_NEURONS)] = 0.0
        object.__setattr__(self, "w_xr", _read_only(w_xr))
        object.__setattr__(self, "w_rr", _read_only(w_rr))
        object.__setattr__(self, "w_ry", _read_only(w_ry))
        # [x, R(t-1)] against [[W_xr], [W_rr]]: one sum over 141 inputs per neuron, not two.
        object.__setattr__(self, "w_in", _read_only(np.concatenate((w_xr, w_rr), axis=1)))
        # W_ry transposed so each output is a contiguous length-50 reduction.
        object.__setattr__(self, "w_out", _read_only(np.ascontiguousarray(w_ry.transpose(0, 2, 1))))

    @property
    def n_genomes(self) -> int:
        """G, the number of distinct weight sets."""
        return self.w_xr.shape[0]

    @property
    def n_rows(self) -> int:
        """N = G * rows_per_genome, the batch size rnn_step expects."""
        return self.n_genomes * self.rows_per_genome


def unpack_genomes(genomes: object, rows_per_genome: int = 1) -> RNNWeights:
    """Split (G, 7150) genomes into weight matrices (docs/design.md §6.3 layout, row-major blocks).

    With rows_per_genome = T, the batch has G * T rows, genome-major (rows g*T .. g*T+T-1 run
    genome g), e.g. one genome's T trials side by side.
    """
    array = validate_genomes(genomes)
    g = array.shape[0]
    w_xr = array[:, :W_XR_SIZE].reshape(g, N_INPUTS, N_NEURONS)
    w_rr = array[:, W_XR_SIZE : W_XR_SIZE + W_RR_SIZE].reshape(g, N_NEURONS, N_NEURONS)
    w_ry = array[:, W_XR_SIZE + W_RR_SIZE : GENOME_LENGTH].reshape(g, N_NEURONS, N_OUTPUTS)
    return RNNWeights(w_xr, w_rr, w_ry, rows_per_genome)


def _check_batch(weights: RNNWeights, array: np.ndarray, width: int, name: str) -> None:
    """Refuse an input whose shape is not (N, width) for this batch."""
    if array.shape != (weights.n_rows, width):
        raise ValueError(f"{name} must have shape ({weights.n_rows}, {width}), got {array.shape}")


def synaptic_input(weights: RNNWeights, x: np.ndarray, r_prev: np.ndarray) -> np.ndarray:
    """synIn (N, 50) = W_xr^T x + W_rr^T R(t-1) with W_rr's diagonal zero, row by row, each sum
    0 + u_0 w_0 + u_1 w_1 + ... in the order of u = [x, R(t-1)] (see the module docstring)."""
    g, t = weights.n_genomes, weights.rows_per_genome
    u = np.concatenate((x, r_prev), axis=1).reshape(g, t, N_INPUTS + N_NEURONS)
    syn_in = np.zeros((g, t, N_NEURONS))
    for k in range(N_INPUTS + N_NEURONS):
        syn_in += u[:, :, k, None] * weights.w_in[:, None, k]
    return syn_in.reshape(g * t, N_NEURONS)


def leaky_activation(syn_in: np.ndarray, r_prev: np.ndarray, leak: float = LEAK) -> np.ndarray:
    """R(t) = (1 - p) tanh(synIn) + p R(t-1)."""
    return (1.0 - leak) * libm.tanh(syn_in) + leak * r_prev


def network_output(weights: RNNWeights, r: np.ndarray) -> np.ndarray:
    """y (N, 2) = W_ry^T R, each output a contiguous per-row reduction over the 50 neurons."""
    g, t = weights.n_genomes, weights.rows_per_genome
    products = r.reshape(g, t, 1, N_NEURONS) * weights.w_out[:, None]
    return products.sum(axis=-1).reshape(g * t, N_OUTPUTS)


def rnn_step(
    weights: RNNWeights, x: np.ndarray, r_prev: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """One control step for N rows: x (N, 91), R(t-1) (N, 50) -> R(t) (N, 50), y (N, 2)."""
    x = np.asarray(x, dtype=np.float64)
    r_prev = np.asarray(r_prev, dtype=np.float64)
    _check_batch(weights, x, N_INPUTS, "x")
    _check_batch(weights, r_prev, N_NEURONS, "r_prev")
    r = leaky_activation(synaptic_input(weights, x, r_prev), r_prev)
    return r, network_output(weights, r)


def rnn_step_joined(weights: RNNWeights, u: np.ndarray, r: np.ndarray) -> np.ndarray:
    """rnn_step with its input joined in place: u (N, 141) C-contiguous float64 holds
    [x, R(t-1)] (what synaptic_input concatenates), r (N, 50) float64 receives R(t), which
    also replaces R(t-1) in u; returns y (N, 2). The same operations as rnn_step, bit for bit,
    without its per-step checks, concatenation and temporaries."""
    g, t = weights.n_genomes, weights.rows_per_genome
    # synaptic_input and leaky_activation in one compiled pass (the same numbers, tested)
    kernels.recurrent_update(u, weights.w_in, t, LEAK, np.empty(N_NEURONS), r)
    # network_output's products and sums, in one compiled pass (the same numbers, tested)
    y = np.empty((g * t, N_OUTPUTS))
    kernels.network_output(r, weights.w_out, t, np.empty(N_NEURONS), np.empty(PAIRWISE_LANES), y)
    return y
