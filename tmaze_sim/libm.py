"""Elementwise tanh, log, cos, sin, tan and hypot from the C library, as numpy ufuncs.

numpy computes these with SIMD code chosen for the CPU it runs on (AVX2, AVX-512, ...), whose
last bits differ between instruction sets and from the C library's (numpy's tanh on about a
third of inputs on an AVX2 machine); one different bit in a trial changes its trajectory. The
trial path (simulator, sensors, network) uses these instead, so that a genome scores the same
on any x86-64 CPU with AVX2 and FMA under the same C library build (docs/design.md §2.2; glibc
has FMA variants of these functions, which a CPU without FMA does not run). numba compiles
each to a call of the C library's function, the one `math` calls, with C semantics (log(0) =
-inf, cos(inf) = nan, with numpy's warnings): the same numbers, tested. Intel's SVML, which
numba would otherwise use for such loops when the icc_rt package is installed, is turned off in
tmaze_sim/__init__.py.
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


@nb.vectorize(["float64(float64, float64)"], cache=True)
def hypot(x: float, y: float) -> float:
    """The C library's hypot elementwise (Python's own math.hypot is another algorithm)."""
    return math.hypot(x, y)


tanh = _c_library(math.tanh)
log = _c_library(math.log)
cos = _c_library(math.cos)
sin = _c_library(math.sin)
tan = _c_library(math.tan)
