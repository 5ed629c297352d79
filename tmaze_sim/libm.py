"""Elementwise tanh, log, cos, sin and tan from the C library, as numpy ufuncs.

numpy computes these with SIMD code chosen for the CPU it runs on (AVX2, AVX-512, ...), whose
last bits differ between instruction sets and from the C library's (numpy's tanh on about a
third of inputs on an AVX2 machine); one different bit in a trial changes its trajectory. The
trial path (simulator, sensors, network) uses these instead, so that a genome scores the same
on any x86-64 machine (docs/design.md §2.2). numba compiles them to calls of the C library's
functions, which math.tanh and friends also call: the same numbers, tested.
"""

import math

import numba as nb

_SIGNATURE = ["float64(float64)"]


@nb.vectorize(_SIGNATURE, cache=True)
def tanh(v: float) -> float:
    """math.tanh elementwise."""
    return math.tanh(v)


@nb.vectorize(_SIGNATURE, cache=True)
def log(v: float) -> float:
    """math.log elementwise (compiled with C semantics: -inf at 0 and nan below, as numpy's)."""
    return math.log(v)


@nb.vectorize(_SIGNATURE, cache=True)
def cos(v: float) -> float:
    """math.cos elementwise (nan at +-inf, as numpy's)."""
    return math.cos(v)


@nb.vectorize(_SIGNATURE, cache=True)
def sin(v: float) -> float:
    """math.sin elementwise (nan at +-inf, as numpy's)."""
    return math.sin(v)


@nb.vectorize(_SIGNATURE, cache=True)
def tan(v: float) -> float:
    """math.tan elementwise (nan at +-inf, as numpy's)."""
    return math.tan(v)
