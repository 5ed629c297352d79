"""Task events as they travel on ``task/events``: one JSON object per std_msgs/String.

Every reader of the topic (controller, recorder, ROS evaluator, bag reader) parses with
`parse_event`, which bounds what it reads and catches whatever the parser raises (a string of
2000 ``[`` raises RecursionError, not a JSONDecodeError), so a hostile message is dropped with a
reason instead of ending the node that received it.
"""

from __future__ import annotations

import json
from typing import Any

from tmaze_sim.errors import UserError

# One task event: {"event": name, "step": control step, ...the event's own fields}, as it is
# written to task/events (one JSON object) and to bags. The events stay dicts: every reader
# parses them from JSON, and each kind of event has its own fields.
TaskEvent = dict[str, Any]
# The events of one control step of a batch: (row, event) pairs, in order.
RowEvents = list[tuple[int, TaskEvent]]

# The simulator's longest event (episode_end with its reward sequence) is well under 1 KiB.
MAX_EVENT_CHARS = 64 * 1024


class EventError(UserError):
    """A task/events message that is not a tmaze event; the message says why."""


def parse_event(text: object) -> TaskEvent:
    """The JSON object of one event message, or EventError (never anything else)."""
    if not isinstance(text, str):
        raise EventError(f"not text but {type(text).__name__}")
    if len(text) > MAX_EVENT_CHARS:
        raise EventError(
            f"{len(text)} characters, more than the {MAX_EVENT_CHARS} an event may have"
        )
    try:
        event = json.loads(text)
    except RecursionError:
        raise EventError("nested too deeply to be an event") from None
    except Exception as exc:  # JSONDecodeError, and whatever else a parser may raise
        raise EventError(f"not JSON ({exc})") from None
    if not isinstance(event, dict):
        raise EventError(f"a JSON {type(event).__name__}, not an object")
    return event


def count_field(event: TaskEvent, key: str) -> int | None:
    """A non-negative integer field of an event (a step, a stamp, a seed), else None."""
    value = event.get(key)
    ok = isinstance(value, int) and not isinstance(value, bool) and value >= 0
    return value if ok else None
