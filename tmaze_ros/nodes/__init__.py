"""The four nodes, one module each, started as `ros2 run tmaze <module>`: thin adapters that turn
messages and parameters into calls of the core packages."""

import re as _re
import sys as _sys


def _node_of_this_process() -> str | None:
    """The node a ``python -c "...from tmaze_ros.nodes.NAME import main..."`` process starts (as
    `tmaze up --processes` and the tests start them), else None (a test, `tmaze up` in one
    process, the console scripts: nodes/start.py guards those)."""
    argv = getattr(_sys, "orig_argv", [])
    code = argv[argv.index("-c") + 1] if "-c" in argv[:-1] else ""
    found = _re.search(r"from tmaze_ros\.nodes\.(\w+) import main\b", code)
    return found.group(1) if found else None


if _node := _node_of_this_process():
    # the start-up signal handlers before the node module's imports (tmaze_ros.startup)
    from tmaze_ros.startup import guard as _guard

    _guard(_node)
