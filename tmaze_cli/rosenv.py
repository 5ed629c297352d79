"""Environment defaults applied by every tmaze entry point before rclpy loads.

DDS stays on this machine unless the user asked otherwise, and a pip-installed tmaze registers
itself with the ament index so `ros2 run`-style lookups find it.

Loopback only by default: unless discovery was widened, every participant takes the Fast DDS
profile ``fastdds_loopback.xml`` (FASTRTPS_DEFAULT_PROFILES_FILE; Fast DDS 2.14 as in Jazzy reads
that name), whose UDP transport is restricted to 127.0.0.1 by ``interfaceWhiteList``, with the
discovery range SYSTEM_DEFAULT so that rmw_fastrtps uses the profile as it is (its LOCALHOST
mode would add a UDP transport on every interface: discovery stayed local, but the sockets
listened on 0.0.0.0, and a peer elsewhere that named this host saw every topic). The one switch
that opens the graph to a real robot's network is ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``;
a profile file of the user's own, or ROS_DISCOVERY_SERVER, is left alone as well.
"""

import argparse
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

LOCALHOST = "LOCALHOST"
RANGE = "ROS_AUTOMATIC_DISCOVERY_RANGE"
PROFILES = "FASTRTPS_DEFAULT_PROFILES_FILE"
LOOPBACK_PROFILE = Path(__file__).with_name("fastdds_loopback.xml")
OPEN_SWITCH = f"{RANGE}=SUBNET"


def loopback_only(environ: dict[str, str] | None = None) -> bool:
    """Whether tmaze's loopback profile is in force in this environment."""
    env = os.environ if environ is None else environ
    return env.get(PROFILES) == str(LOOPBACK_PROFILE)


def apply_defaults(environ: dict[str, str] | None = None) -> None:
    """Loopback-only DDS unless discovery was widened (LOCALHOST discovery where a profile of
    the user's own is in force), and this prefix on AMENT_PREFIX_PATH."""
    env = os.environ if environ is None else environ
    own_choice = env.get(PROFILES) or env.get("ROS_DISCOVERY_SERVER")
    if (env.get(RANGE) or LOCALHOST) == LOCALHOST and not own_choice:
        env[PROFILES] = str(LOOPBACK_PROFILE)
        env[RANGE] = "SYSTEM_DEFAULT"
    elif not env.get(RANGE):
        env[RANGE] = LOCALHOST
    marker = Path(sys.prefix) / "share" / "ament_index" / "resource_index" / "packages" / "tmaze"
    prefixes = [p for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    if marker.exists() and sys.prefix not in prefixes:
        env["AMENT_PREFIX_PATH"] = os.pathsep.join([*prefixes, sys.prefix])


def node_main(
    prog: str,
    parser: argparse.ArgumentParser,
    argv: Sequence[str] | None,
    parameters: Callable[[argparse.Namespace], dict[str, Any]],
    make: Callable[[list], Any],
) -> int:
    """The console entry point every tmaze node shares.

    Options before `--ros-args` go to `parser` (so `--help` needs no ROS); `parameters(args)`
    maps them to parameter overrides (None: not given); `make(overrides)` builds the node
    wrapper (with `.node` and `.destroy()`), which is spun until SIGINT or SIGTERM, then
    destroyed. A bad parameter (ValueError, rclpy's ParameterException) is reported in one line
    with exit status 2.

    The signals are caught here, not by rclpy: its handler can fire while the executor builds
    its wait set and then never wake it, so the spin polls a flag every 0.1 s instead.

    The node spins on rclpy's EventsExecutor, which dispatches each message as it arrives from
    C++; the SingleThreadedExecutor rebuilds its wait set in Python for every callback, and a
    lockstep step (13 messages out of the simulator, 11 callbacks in the controller) took 3.3
    ms on it against 1.9 ms here (`tmaze bench`, ros_lockstep_rtf 19 -> 33).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    split = argv.index("--ros-args") if "--ros-args" in argv else len(argv)
    args = parser.parse_args(argv[:split])
    apply_defaults()
    import signal
    import threading

    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.experimental import EventsExecutor
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    overrides = [Parameter(k, value=v) for k, v in parameters(args).items() if v is not None]
    rclpy.init(args=[prog, *argv[split:]], signal_handler_options=SignalHandlerOptions.NO)
    wrapper = None
    try:
        wrapper = make(overrides)
        executor = EventsExecutor()
        executor.add_node(wrapper.node)
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
        executor.shutdown()
    except (ValueError, ParameterException) as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 2
    finally:
        if wrapper is not None:
            wrapper.destroy()
        rclpy.try_shutdown()
    return 0
