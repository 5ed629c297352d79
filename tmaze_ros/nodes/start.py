"""The nodes' console scripts (`ros2 run tmaze sim_node` ...): the start-up signal handlers
first (`tmaze_ros.startup`), then the node's module, whose imports take seconds, and its main.

Nothing but the standard library is imported before the handlers are in place. Other ways of
starting a node, ``python -c "from tmaze_ros.nodes.sim_node import main; ..."`` among them, get
the handlers from `entry.node_main` once the module is imported."""

from __future__ import annotations

import importlib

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
