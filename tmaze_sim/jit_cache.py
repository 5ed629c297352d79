"""Which compiled (numba) kernels numba's on-disk cache does not hold yet.

Every kernel is compiled with ``cache=True``: the first process after an install compiles them
(15 s on an idle 2-core machine, up to a minute on a loaded one) and writes them to numba's
cache (``__pycache__`` beside the module, or ``NUMBA_CACHE_DIR``); later processes load them in
a fraction of a second. A node asks here before its first call, so that it can say what it is
doing instead of sitting silent through the compilation.
"""

from __future__ import annotations

import os
import time
import types
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Protocol

FIRST_COMPILE_S = (15, 60)  # what the first compilation takes, idle to loaded 2-core machine


def _kernels(sources: tuple[types.ModuleType | object, ...]) -> list[tuple[str, object]]:
    """(name, dispatcher) of each source: a dispatcher itself, or every one a module holds."""
    out = []
    for source in sources:
        if isinstance(source, types.ModuleType):
            for name, value in sorted(vars(source).items()):
                out.append((f"{source.__name__}.{name}", value))
        else:
            out.append((getattr(source, "__qualname__", repr(source)), source))
    return out


def uncached_kernels(*sources: types.ModuleType | object) -> list[str]:
    """The kernels of ``sources`` (modules, or numba dispatchers) whose compiled code is not in
    numba's cache yet; inlined kernels, which have no cache of their own, are left out."""
    out = []
    for name, value in _kernels(sources):
        cache = getattr(value, "_cache", None)
        index = getattr(getattr(cache, "_cache_file", None), "_index_path", None)
        options = getattr(value, "targetoptions", {})
        if index is None or options.get("inline") == "always":
            continue
        if not os.path.exists(index):
            out.append(name)
    return out


def compile_notice(kernels: list[str], expected_s: tuple[float, float] = FIRST_COMPILE_S) -> str:
    """The log line before compiling ``kernels`` (``expected_s``: how long that takes, idle to
    loaded)."""
    low, high = expected_s
    return (
        f"first start since the install: numba compiles {len(kernels)} kernels into its cache "
        f"({low:g} to {high:g} s; later starts load them in about a second): "
        + ", ".join(k.rsplit(".", 1)[-1] for k in kernels)
    )


class _Logger(Protocol):
    def info(self, message: str) -> object: ...


@contextmanager
def compiling(
    logger: _Logger,
    *sources: types.ModuleType | object,
    expected_s: tuple[float, float] = FIRST_COMPILE_S,
) -> Iterator[None]:
    """Around a node's first calls of the kernels of ``sources`` (modules, or dispatchers):
    where numba's cache lacks some, say so before (with ``expected_s``, how long it takes), and
    how long it took after."""
    missing = uncached_kernels(*sources)
    if missing:
        logger.info(compile_notice(missing, expected_s))
    start = time.monotonic()
    yield
    if missing:
        logger.info(f"compiled in {time.monotonic() - start:.1f} s, into numba's cache")
