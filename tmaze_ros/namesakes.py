"""A second node of the same name on the domain: found and named, never silently mixed in.

Two simulators (or two controllers) of one name on one domain share every topic and service: a
second controller answers the simulator's readings too, and lockstep takes whichever answer comes
first, so results change without a word. `watch_namesakes` gives a node a steady-clock timer that
warns, naming the node and the domain, whenever more nodes of its full name appear in the graph;
`tmaze up` refuses to start beside one (`find_namesakes`).

A node killed with SIGKILL stays in the graph until its DDS participant's lease runs out (about
20 s with Fast DDS's defaults), so a namesake can also be one that was just killed.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterable
from typing import TYPE_CHECKING

from .guard import ThrottledLog, guarded
from .interfaces import ros

if TYPE_CHECKING:
    from rclpy.node import Node
    from rclpy.timer import Timer

CHECK_PERIOD_S = 2.0


def full_name(name: str, namespace: str) -> str:
    return f"{namespace.rstrip('/')}/{name}"


def graph_names(node: Node) -> list[str]:
    """The full names of every node this node's participant has discovered, itself included
    (a name appears once per node that has it)."""
    return [full_name(n, ns) for n, ns in node.get_node_names_and_namespaces()]


def domain() -> str:
    return os.environ.get("ROS_DOMAIN_ID", "0")


def watch_namesakes(node: Node, period_s: float = CHECK_PERIOD_S) -> Timer:
    """Warn, every time their number grows, about other nodes of ``node``'s full name."""
    me = node.get_fully_qualified_name()
    seen = 0

    def check() -> None:
        nonlocal seen
        others = graph_names(node).count(me) - 1
        if others > seen:
            node.get_logger().warning(
                f"{others} other node(s) named {me} on ROS_DOMAIN_ID={domain()}: they share "
                "this node's topics and services and change its results; stop them, or run "
                "this graph on another ROS_DOMAIN_ID or namespace"
            )
        seen = max(others, 0)

    steady = ros().RclpyClock(clock_type=ros().ClockType.STEADY_TIME)
    log = ThrottledLog(node.get_logger())
    return node.create_timer(period_s, guarded(log, "namesakes", check), clock=steady)


def find_namesakes(node: Node, names: Iterable[str], wait_s: float) -> list[str]:
    """Those of ``names`` (full names) already in the graph, waiting up to ``wait_s`` for
    discovery to report them (at once when one is found)."""
    wanted = set(names)
    deadline = time.monotonic() + wait_s
    while True:
        found = sorted(wanted & set(graph_names(node)))
        if found or time.monotonic() >= deadline:
            return found
        time.sleep(0.05)
