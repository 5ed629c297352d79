"""Callbacks that cannot end a node, and warnings that a flood cannot multiply.

Every subscription, service and timer callback of a tmaze node is wrapped by `guarded`: whatever
it raises on the data it was handed is logged and the message dropped, so one hostile or broken
message never leaves `spin_once` and ends the node. The warnings go through `ThrottledLog`, which
says each kind of problem at most once per period with a count of the repeats, so a flood of bad
messages costs a log line a second, not one per message.

ROS-free: the logger is anything with a ``warning(str)`` method (an rclpy logger, a
``logging.Logger``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from functools import wraps
from typing import Any, Protocol

LOG_PERIOD_S = 1.0


class Logger(Protocol):
    def warning(self, message: str) -> Any: ...


class ThrottledLog:
    """Warnings keyed by kind: the first at once, then at most one per ``period_s`` that says
    how many of that kind were suppressed since the last one."""

    def __init__(
        self,
        logger: Logger,
        period_s: float = LOG_PERIOD_S,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._logger = logger
        self._period_s = period_s
        self._clock = clock
        self._last: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        """Every warning asked for, by kind, logged or not."""

    def warning(self, kind: str, message: str) -> bool:
        """Log ``message`` unless one of this kind was logged under ``period_s`` ago; returns
        whether it was logged."""
        self.counts[kind] = self.counts.get(kind, 0) + 1
        now = self._clock()
        last = self._last.get(kind)
        if last is not None and now - last < self._period_s:
            self._suppressed[kind] = self._suppressed.get(kind, 0) + 1
            return False
        repeats = self._suppressed.pop(kind, 0)
        if repeats and last is not None:  # suppressed only after a message was logged
            message += f" ({repeats} more like it in the last {now - last:.1f} s)"
        self._last[kind] = now
        self._logger.warning(message)
        return True


def guarded(log: ThrottledLog, what: str, callback: Callable[..., Any]) -> Callable[..., Any]:
    """``callback`` that logs (throttled, under ``what``) and drops anything it raises.

    A service callback (two arguments: request, response) answers with ``success = False`` and
    the error as ``message`` when its response has those fields, so the caller is never left
    waiting; other callbacks return None.
    """

    @wraps(callback)
    def run(*args: Any) -> Any:
        try:
            return callback(*args)
        except Exception as exc:  # the point: no callback ends the node
            log.warning(what, f"{what}: dropped ({type(exc).__name__}: {_brief(exc)})")
            if len(args) == 2 and hasattr(args[1], "success"):
                response = args[1]
                response.success = False
                if hasattr(response, "message"):
                    response.message = f"{type(exc).__name__}: {_brief(exc)}"
                return response
            return None

    return run


def _brief(exc: BaseException, limit: int = 200) -> str:
    """The exception's text cut to ``limit`` characters (it may quote a huge message)."""
    text = str(exc)
    return text if len(text) <= limit else text[:limit] + "..."
