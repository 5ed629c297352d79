"""The console entry point every tmaze node shares: options, environment defaults, rclpy, spin."""

from __future__ import annotations

import argparse
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, Protocol

from tmaze_contract.env import PROFILE_FIX, apply_defaults, profile_problem

from .interfaces import ros
from .startup import StartupGuard, StartupInterrupted, guard, stopped

if TYPE_CHECKING:
    from rclpy.node import Node
    from rclpy.parameter import Parameter


class NodeWrapper(Protocol):
    """What every tmaze node class is: the rclpy Node it spins, and how to take it down."""

    @property
    def node(self) -> Node: ...

    def destroy(self) -> None: ...


class NodeFailureError(Exception):
    """A node cannot go on (its output failed: a full disk): `node_main` ends it with this
    message in one line and exit status 2, instead of a traceback."""


# How long a stopping node goes on taking in what had already reached it (see `settle`).
SETTLE_IDLE_S = 0.25
SETTLE_MAX_S = 2.0


def settle(
    progress: Callable[[], int],
    wait: Callable[[], None],
    idle_s: float = SETTLE_IDLE_S,
    max_s: float = SETTLE_MAX_S,
) -> bool:
    """Call `wait` until `progress()` has not changed for `idle_s`, at most `max_s` in all.

    For a node that is stopping but should first take in what has already reached it (the
    recorder: messages in its DDS queue at a SIGINT). `wait` spins the node once, or sleeps while
    another thread spins it. True if it went idle, False if `max_s` ran out (a source that keeps
    publishing).
    """
    start = last_change = time.monotonic()
    seen = progress()
    while (now := time.monotonic()) - last_change < idle_s:
        if now - start >= max_s:
            return False
        wait()
        if (count := progress()) != seen:
            seen, last_change = count, time.monotonic()
    return True


def node_main(
    prog: str,
    parser: argparse.ArgumentParser,
    argv: Sequence[str] | None,
    parameters: Callable[[argparse.Namespace], dict[str, Any]],
    make: Callable[[list[Parameter]], NodeWrapper],
    settle_progress: Callable[[Any], int] | None = None,
) -> int:
    """The console entry point every tmaze node shares.

    Options before `--ros-args` go to `parser` (so `--help` needs no ROS); `parameters(args)`
    maps them to parameter overrides (None: not given); `make(overrides)` builds the node
    wrapper (with `.node` and `.destroy()`), which is spun until SIGINT or SIGTERM, then
    destroyed. A bad parameter (ValueError, rclpy's ParameterException) is reported in one line
    with exit status 2.

    With `settle_progress` (a count of the wrapper's work done, e.g. messages taken in), the
    node is spun on after the signal until that count stops moving (`settle`), so that what
    had reached it is not lost; such a node takes a signal during its construction as a stop
    too, not as the end of its start-up.

    The signals are caught here, not by rclpy: its handler can fire while the executor builds
    its wait set and then never wake it, so the spin polls a flag every 0.1 s instead. Until the
    node spins, a signal ends it within a second, however far its start-up has got
    (`tmaze_ros.startup`: rclpy's import and init, the node's construction and numba's compile).

    The node spins on rclpy's EventsExecutor, which dispatches each message as it arrives from
    C++; the SingleThreadedExecutor rebuilds its wait set in Python for every callback, and a
    lockstep step (13 messages out of the simulator, 11 callbacks in the controller) took 3.3
    ms on it against 1.9 ms here (`tmaze bench`, ros_lockstep_rtf 19 -> 33).
    """
    startup = guard(prog)  # before rclpy's import, its init and the node's compile
    startup.raising = True
    try:
        return _node_main(prog, parser, argv, parameters, make, settle_progress, startup)
    except BaseException:
        # the interrupt itself, or what the code it interrupted made of it (an import's
        # RuntimeError, a failed node construction)
        if startup.received is not None and startup.starting:
            stopped(prog, StartupInterrupted(startup.received))
        raise
    finally:
        startup.close()  # the process's own handlers again (a caller in its own process)


def _node_main(
    prog: str,
    parser: argparse.ArgumentParser,
    argv: Sequence[str] | None,
    parameters: Callable[[argparse.Namespace], dict[str, Any]],
    make: Callable[[list[Parameter]], NodeWrapper],
    settle_progress: Callable[[Any], int] | None,
    startup: StartupGuard,
) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    split = argv.index("--ros-args") if "--ros-args" in argv else len(argv)
    args = parser.parse_args(argv[:split])
    apply_defaults()
    if problem := profile_problem():
        print(f"{prog}: {problem}; {PROFILE_FIX}", file=sys.stderr)
        return 2
    r = ros()
    rclpy = r.rclpy
    stop = threading.Event()
    overrides = [r.Parameter(k, value=v) for k, v in parameters(args).items() if v is not None]
    wrapper: NodeWrapper | None = None
    status = 0
    initialised = False
    try:
        rclpy.init(args=[prog, *argv[split:]], signal_handler_options=r.SignalHandlerOptions.NO)
        initialised = True
        # A node that saves what reached it (the recorder) takes its signals as a stop from
        # before its construction: it opens its bag and subscribes there, and a signal then,
        # ending the process, could cut the bag short and lose what its subscriptions had
        # taken in; so construction finishes, the spin settles, and the bag is closed whole
        if settle_progress is not None and not startup.running(stop.set):
            return 0
        wrapper = make(overrides)
        executor = r.EventsExecutor()
        executor.add_node(wrapper.node)
        if not startup.running(stop.set):  # from here a signal stops the spin below
            stop.set()
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
        if settle_progress is not None and rclpy.ok():
            done = wrapper
            if not settle(
                lambda: settle_progress(done), lambda: executor.spin_once(timeout_sec=0.05)
            ):
                print(
                    f"{prog}: still receiving after {SETTLE_MAX_S:.0f} s; stopped", file=sys.stderr
                )
        executor.shutdown()
    except (ValueError, r.ParameterException, NodeFailureError) as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        status = 2
    finally:
        if wrapper is not None:
            try:
                wrapper.destroy()
            except NodeFailureError as exc:
                print(f"{prog}: {exc}", file=sys.stderr)
                status = 2
        if initialised:
            rclpy.try_shutdown()
    return status
