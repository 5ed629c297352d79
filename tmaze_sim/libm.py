"""Elementwise tanh, log, cos, sin and tan from the C library, as numpy ufuncs.

numpy computes these with SIMD code chosen for the CPU it runs on (AVX2, AVX-512, ...), whose
last bits differ between instruction sets and from the C library's (numpy's tanh on about a
third of inputs on an AVX2 machine); one different bit in a trial changes its trajectory. The
trial path (simulator, sensors, network) uses these instead, so that a genome scores the same
on any x86-64 machine (docs/design.md §2.2). numba compiles each to a call of the C library's
function, the one `math` calls, with C semantics (log(0) = -inf, cos(inf) = nan, with numpy's
warnings): the same numbers, tested.
"""

import math
from collections.abc import Callable

import numba as nb
import numpy as np


def _c_library(function: Callable[[float], float]) -> np.ufunc:
    """`function` (one of math's) elementwise, compiled."""

    @nb.vectorize(["float64(float64)"], cache=True)
    def elementwise(v: float) -> float:
        return function(v)

    return elementwise


tanh = _c_library(math.tanh)
log = _c_library(math.log)
cos = _c_library(math.cos)
sin = _c_library(math.sin)
tan = _c_library(math.tan)
