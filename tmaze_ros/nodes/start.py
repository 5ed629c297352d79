"""The nodes' console scripts (`ros2 run tmaze sim_node` ...): the start-up signal handlers
first (`tmaze_ros.startup`), then the node's module, whose imports take seconds, and its main.

Nothing but the standard library is imported before the handlers are in place. Other ways of
starting a node, ``python -c "from tmaze_ros.nodes.sim_node import main; ..."`` among them, get
the handlers from `entry.node_main` once the module is imported."""

from __future__ import annotations

import importlib
import sys
from collections.abc import Mapping

from tmaze_ros.startup import StartupInterrupted, guard, stopped


def _run(name: str) -> int:
    startup = guard(name)
    try:
        module = importlib.import_module(f"tmaze_ros.nodes.{name}")
    except BaseException:
        # the interrupt itself, or what an import made of it (a RuntimeError out of a class
        # body's __set_name__, numpy's finfo among them)
        if startup.received is not None:
            stopped(name, StartupInterrupted(startup.received))
        raise
    status: int = module.main()
    return status


def node_command(name: str, parameters: Mapping[str, object] = {}) -> list[str]:
    """The command line that starts node ``name`` in this interpreter as its console script does
    (the handlers before the imports), with ``parameters`` as ``--ros-args -p k:=v``: for the
    graph of `tmaze up --processes`, the benchmark and the tests, which need no installed
    script."""
    code = f"import sys; from {__name__} import {name}; sys.exit({name}())"
    command = [sys.executable, "-c", code, "--ros-args"]
    for key, value in parameters.items():
        text = str(value).lower() if isinstance(value, bool) else str(value)
        command += ["-p", f"{key}:={text}"]
    return command


def sim_node() -> int:
    return _run("sim_node")


def controller_node() -> int:
    return _run("controller_node")


def evolver_node() -> int:
    return _run("evolver_node")


def recorder_node() -> int:
    return _run("recorder_node")


def description_node() -> int:
    return _run("description_node")
