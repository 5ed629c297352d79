"""Every wait of the suite: a deadline on a condition, scaled by one factor for a busy machine.

A test never sleeps for a fixed time hoping that something has happened by then; it waits for
the condition itself (`wait_until`), and the deadline only bounds how long a failure takes to
show. Deadlines are written as what an idle 2-core machine needs with room to spare, and
multiplied by `scale()`:

    TMAZE_TEST_TIMEOUT_SCALE=8 .venv/bin/pytest -q     # a machine loaded far beyond its cores

The default, 4, is sized so that the suite passes at a load average of twice the cores (every
process then gets about a third of a core, three times slower than idle), with room left over.
The factor also reaches the nodes' and clients' own deadlines that a test sets (a
`RosEvaluator`'s service_timeout_s, `ros_bench`'s startup_timeout_s): the product's defaults
stay as they are. A wait for something *not* to happen (no message arrives in 2 s) cannot fail
because the machine is slow and need not be scaled.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from typing import TypeVar

SCALE_ENV = "TMAZE_TEST_TIMEOUT_SCALE"
DEFAULT_SCALE = 4.0

T = TypeVar("T")


def scale() -> float:
    """The factor every deadline of the suite is multiplied by (TMAZE_TEST_TIMEOUT_SCALE)."""
    text = os.environ.get(SCALE_ENV, "")
    if not text:
        return DEFAULT_SCALE
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{SCALE_ENV} must be a number, got {text!r}") from None
    if not value > 0:
        raise ValueError(f"{SCALE_ENV} must be positive, got {text!r}")
    return value


def scaled(seconds: float) -> float:
    """A deadline of ``seconds`` on an idle machine, for this one."""
    return seconds * scale()


def wait_until(
    condition: Callable[[], T],
    timeout: float,
    *,
    poll: float = 0.05,
    step: Callable[[], object] | None = None,
) -> T:
    """``condition()``'s first true value, polled until ``scaled(timeout)`` seconds have passed
    (then its last, false, value). ``step`` is called between polls instead of sleeping ``poll``
    (e.g. spinning an executor once)."""
    deadline = time.monotonic() + scaled(timeout)
    while True:
        value = condition()
        if value or time.monotonic() > deadline:
            return value
        if step is not None:
            step()
        else:
            time.sleep(poll)
