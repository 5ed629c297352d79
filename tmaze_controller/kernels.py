"""Compiled (numba) kernels of the controller's per-step glue: sensor readings -> network input,
and the reflex and wheel command around the network.

Each computes, bit for bit (tested), what the numpy functions of sensors.py and avoidance.py
compute, in one pass over the batch instead of a dozen numpy calls.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np

from tmaze_sim.kernels import interp_scalar
from tmaze_sim.robot import CAMERA_HEIGHT, CAMERA_WIDTH, N_ACCEL, N_IR

FLOAT_MAX = float(np.finfo(np.float64).max)
# Where each sensor's values start in the network input x (docs/design.md §6.1).
ACCEL_INPUT, CAMERA_INPUT = N_IR, N_IR + N_ACCEL


class InputTables(NamedTuple):
    """What network_inputs reads (sensors.py's numbers): the IR table distance -> raw value and
    the raw maximum, gravity, the accelerometer's reading at rest (g) and its limit (g), and the
    grey maximum."""

    table_distance: np.ndarray
    table_raw: np.ndarray
    raw_max: float
    gravity: float
    accel_rest: np.ndarray
    accel_limit: float
    grey_max: float


class ReflexTables(NamedTuple):
    """What avoidance reads (avoidance.reflex_tables): the inverse IR table and the raw maximum,
    each sensor's reading at contact, the cosine and sign of its heading, and the reflex's onset
    clearance (m) and drive and turn gains (rad/s)."""

    raw_reversed: np.ndarray
    distance_reversed: np.ndarray
    raw_max: float
    contact: np.ndarray
    cos_yaw: np.ndarray
    sign_yaw: np.ndarray
    onset: float
    drive_gain: float
    turn_gain: float


# _nrt is a private numba option, absent from numba's type stubs
@nb.njit(cache=True, error_model="numpy", _nrt=False, nogil=True)  # type: ignore[call-overload]
def network_inputs(ranges, accel, image, tables, x):
    """x (N, 91) = [proximity_input, accelerometer_input, camera_input] of raw readings: IR
    distances (N, 8), accelerations (N, 3) m/s^2, grey images (N, 8, 10); tables:
    InputTables."""
    table_d, table_raw, raw_max = tables.table_distance, tables.table_raw, tables.raw_max
    gravity, rest, limit = tables.gravity, tables.accel_rest, tables.accel_limit
    grey_max = tables.grey_max
    for r in range(x.shape[0]):
        for k in range(N_IR):
            d = np.float64(ranges[r, k])
            x[r, k] = interp_scalar(math.inf if math.isnan(d) else d, table_d, table_raw) / raw_max
        for k in range(N_ACCEL):
            a = np.float64(accel[r, k])
            g = rest[k] if math.isnan(a) else a / gravity
            x[r, ACCEL_INPUT + k] = min(max(g, -limit), limit)
        for row in range(CAMERA_HEIGHT):
            for col in range(CAMERA_WIDTH):
                pixel = CAMERA_INPUT + CAMERA_WIDTH * row + col
                x[r, pixel] = np.float64(image[r, row, col]) / grey_max


# _nrt is a private numba option, absent from numba's type stubs
@nb.njit(cache=True, error_model="numpy", _nrt=False, nogil=True)  # type: ignore[call-overload]
def avoidance(p, reflex, out):
    """avoidance_wheel_speeds of proximity inputs p (N, 8), into out (N, 2); reflex:
    ReflexTables."""
    raw_rev, d_rev, raw_max = reflex.raw_reversed, reflex.distance_reversed, reflex.raw_max
    contact, cos_yaw, sign_yaw = reflex.contact, reflex.cos_yaw, reflex.sign_yaw
    onset, k_drive, k_turn = reflex.onset, reflex.drive_gain, reflex.turn_gain
    for r in range(p.shape[0]):
        closest, least = 0, math.inf
        for k in range(N_IR):
            v = p[r, k]
            # nan_to_num(p, nan=0.0): NaN reads as far, +-inf as the largest floats
            v = 0.0 if math.isnan(v) else min(max(v, -FLOAT_MAX), FLOAT_MAX)
            clearance = interp_scalar(v * raw_max, raw_rev, d_rev) - contact[k]
            if k == 0 or clearance < least:
                closest, least = k, clearance
        strength = min(max(1.0 - least / onset, 0.0), 1.0)
        drive = -k_drive * strength * cos_yaw[closest]
        turn = -k_turn * strength * sign_yaw[closest]
        out[r, 0] = drive - turn
        out[r, 1] = drive + turn


# _nrt is a private numba option, absent from numba's type stubs
@nb.njit(cache=True, error_model="numpy", _nrt=False, nogil=True)  # type: ignore[call-overload]
def wheel_command(network_y, avoid, low, high, wheels, changed):
    """motor_command and reflex_changed_command in one pass: wheels (N, 2) and whether the
    reflex changed each row's command (N,)."""
    for r in range(network_y.shape[0]):
        changed[r] = False
        for k in range(2):
            y = network_y[r, k]
            y = y if math.isfinite(y) else 0.0
            wheels[r, k] = min(max(y + avoid[r, k], low), high)
            if wheels[r, k] != min(max(y, low), high):
                changed[r] = True


# _nrt is a private numba option, absent from numba's type stubs
@nb.njit(cache=True, error_model="numpy", _nrt=False, nogil=True)  # type: ignore[call-overload]
def recurrent_update(u, w_in, rows_per_genome, leak, syn_in, r):
    """network.synaptic_input and leaky_activation of u (N, 141) = [x, R(t-1)] and the stacked
    weights (G, 141, 50), row n with genome n // rows_per_genome: R(t) = (1 - p) tanh(synIn) +
    p R(t-1), the same operations in the same order, into r (N, 50) and u[:, 91:]. syn_in:
    scratch (50,)."""
    keep = 1.0 - leak
    start = u.shape[1] - r.shape[1]
    for n in range(r.shape[0]):
        g = n // rows_per_genome
        syn_in[:] = 0.0
        for k in range(u.shape[1]):
            for j in range(r.shape[1]):
                syn_in[j] += u[n, k] * w_in[g, k, j]
        for j in range(r.shape[1]):
            value = keep * math.tanh(syn_in[j]) + leak * u[n, start + j]
            r[n, j] = value
            u[n, start + j] = value


# _nrt is a private numba option, absent from numba's type stubs
@nb.njit(cache=True, error_model="numpy", _nrt=False, nogil=True)  # type: ignore[call-overload]
def network_output(r, w_out, rows_per_genome, products, partials, y):
    """network.network_output: y (N, 2) = W_ry^T R of R (N, 50) and W_ry transposed (G, 2, 50),
    row n with genome n // rows_per_genome, each output the products' sum as numpy's add
    reduction forms it along a contiguous axis of up to 128 terms: its identity 0 plus the
    pairwise sum, len(partials) interleaved partial sums (numpy's 8) joined as a binary tree,
    then the rest in order. products, partials: scratch (50,) and (8,)."""
    m, lanes = r.shape[1], len(partials)
    for n in range(r.shape[0]):
        g = n // rows_per_genome
        for k in range(w_out.shape[1]):
            for j in range(m):
                products[j] = r[n, j] * w_out[g, k, j]
            if m < lanes:
                total = -0.0
                for j in range(m):
                    total += products[j]
            else:
                for j in range(lanes):
                    partials[j] = products[j]
                i = lanes
                while i < m - (m % lanes):
                    for j in range(lanes):
                        partials[j] += products[i + j]
                    i += lanes
                width = lanes
                while width > 1:
                    width //= 2
                    for j in range(width):
                        partials[j] = partials[2 * j] + partials[2 * j + 1]
                total = partials[0]
                while i < m:
                    total += products[i]
                    i += 1
            y[n, k] = 0.0 + total
