"""`tmaze doctor`: one line per thing a user needs, each failure with its fix."""

from __future__ import annotations

import os
import shutil
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

from tmaze_contract import env as ros_env
from tmaze_contract.sockets import beyond_loopback, bound_addresses

MIN_FREE_DISK = 2 * 1024**3  # a paper-preset study writes about a GiB of bags
DDS_TIMEOUT = 10.0  # s for discovery, one message and one service call
# rcl's accepted values; unset means SUBNET.
DISCOVERY_RANGES = {
    "LOCALHOST": "this machine only",
    "SUBNET": "the local network, by multicast",
    "SYSTEM_DEFAULT": "the middleware's own settings",
    "OFF": "no discovery, not even on this machine",
}
MAX_DOMAIN_ID = 232  # Fast DDS maps larger IDs past the UDP port range
DDS_FIX = (
    "Fast DDS needs the loopback interface up (ip link set lo up), UDP on it not firewalled "
    "and a writable /dev/shm; check ROS_DOMAIN_ID and ROS_AUTOMATIC_DISCOVERY_RANGE"
)


@dataclass
class Check:
    """The outcome of one check: a one-line detail and, for a failure, how to fix it."""

    name: str
    ok: bool
    detail: str
    fix: str = ""


def check_python() -> Check:
    """A Python the ROS 2 Jazzy wheels exist for."""
    v = sys.version_info
    ok = (3, 11) <= (v.major, v.minor) <= (3, 12)
    return Check(
        "python",
        ok,
        f"Python {v.major}.{v.minor}.{v.micro}",
        "use Python 3.11 or 3.12 (the ROS 2 Jazzy wheels are built for them)",
    )


def exchange(timeout: float = DDS_TIMEOUT) -> tuple[bool, bool, str]:
    """Two nodes in two contexts (two DDS participants) exchange a message and a service call:
    (message received, service answered, the rmw implementation)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.utilities import get_rmw_implementation_identifier
    from std_msgs.msg import String
    from std_srvs.srv import Trigger

    def answer(_request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        response.success = True
        return response

    contexts = [Context(), Context()]
    try:
        for c in contexts:
            rclpy.init(context=c)
        a = rclpy.create_node("tmaze_doctor_a", context=contexts[0])
        b = rclpy.create_node("tmaze_doctor_b", context=contexts[1])
        got: list[str] = []

        def ping(m: String) -> None:
            got.append(m.data)

        b.create_subscription(String, "tmaze_doctor/ping", ping, 10)
        b.create_service(Trigger, "tmaze_doctor/check", answer)
        pub = a.create_publisher(String, "tmaze_doctor/ping", 10)
        client = a.create_client(Trigger, "tmaze_doctor/check")
        executors = [SingleThreadedExecutor(context=c) for c in contexts]
        executors[0].add_node(a)
        executors[1].add_node(b)
        future = None
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not (got and future and future.done()):
            if not got:
                pub.publish(String(data="ping"))
            if future is None and client.service_is_ready():
                future = client.call_async(Trigger.Request())
            for e in executors:
                e.spin_once(timeout_sec=0.02)
        answered = future is not None and future.done() and future.result().success
        return bool(got), answered, get_rmw_implementation_identifier()
    finally:
        for c in contexts:
            c.try_shutdown()


def check_dds() -> Check:
    """rclpy imports, and a message and a service call go through DDS on this machine."""
    start = time.monotonic()
    try:
        got, answered, rmw = exchange()
    except ImportError as exc:
        return Check(
            "dds",
            False,
            f"rclpy does not import: {exc}",
            "reinstall: pip install 'ros-jazzy-rclpy[fastrtps]' ros-jazzy-common-interfaces",
        )
    except Exception as exc:  # rcl refuses to start (bad environment, no transport)
        return Check("dds", False, f"rclpy does not start: {exc}", DDS_FIX)
    if got and answered:
        return Check(
            "dds",
            True,
            f"rclpy ({rmw}): two nodes exchanged a message and a service call "
            f"in {time.monotonic() - start:.1f} s",
        )
    return Check(
        "dds",
        False,
        f"rclpy ({rmw}): message {'received' if got else 'not received'}, "
        f"service {'answered' if answered else 'not answered'} in {DDS_TIMEOUT:.0f} s",
        DDS_FIX,
    )


def check_discovery() -> Check:
    """The discovery range, domain and static peers in force (tmaze defaults to loopback only)."""
    rng = os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") or "SUBNET"
    domain = os.environ.get("ROS_DOMAIN_ID") or "0"
    peers = os.environ.get("ROS_STATIC_PEERS", "")
    if rng not in DISCOVERY_RANGES:
        return Check(
            "discovery",
            False,
            f"ROS_AUTOMATIC_DISCOVERY_RANGE={rng!r} is not a discovery range",
            f"set it to one of {', '.join(DISCOVERY_RANGES)} (or unset it: tmaze uses LOCALHOST)",
        )
    if not (domain.isdigit() and int(domain) <= MAX_DOMAIN_ID):
        return Check(
            "discovery",
            False,
            f"ROS_DOMAIN_ID={domain!r} is not a domain ID",
            f"set ROS_DOMAIN_ID to an integer 0..{MAX_DOMAIN_ID} (0..101 is safe on Linux)",
        )
    if problem := ros_env.profile_problem():
        return Check("discovery", False, problem, ros_env.PROFILE_FIX)
    # What the nodes bind, not what the settings promise: a participant made as a node makes one.
    bound = participant_sockets()
    beyond = beyond_loopback(bound)
    if beyond and (ros_env.loopback_only() or rng == ros_env.LOCALHOST):
        shown = ", ".join(f"{proto} {ip}:{port}" for proto, ip, port in beyond[:3])
        return Check(
            "discovery",
            False,
            f"range {rng}, but a DDS participant here binds {len(beyond)} socket(s) beyond "
            f"loopback ({shown}): a peer elsewhere that names this host sees every topic",
            f"unset {ros_env.PROFILES} and {ros_env.RANGE} (tmaze then uses its loopback-only "
            "profile), or widen the range on purpose",
        )
    if ros_env.loopback_only():
        detail = (
            f"loopback only (tmaze's Fast DDS profile: all {len(bound)} sockets of a participant "
            f"on 127.0.0.1, read in /proc/net), ROS_DOMAIN_ID {domain}; {ros_env.OPEN_SWITCH} "
            "opens it to the network"
        )
        if peers:
            return Check(
                "discovery",
                False,
                f"{detail}, so ROS_STATIC_PEERS={peers!r} cannot be reached",
                f"export {ros_env.OPEN_SWITCH} to reach them (or unset ROS_STATIC_PEERS)",
            )
        return Check("discovery", True, detail)
    return Check(
        "discovery",
        True,
        f"range {rng} ({DISCOVERY_RANGES[rng]}), ROS_DOMAIN_ID {domain}, "
        f"static peers {peers or 'none'}",
    )


def participant_sockets() -> list[tuple[str, str, int]]:
    """The sockets a DDS participant of this environment binds (as every tmaze node's does):
    those this process holds once a node is up, less those it held before; empty without
    rclpy."""
    try:
        import rclpy
        from rclpy.context import Context
    except ImportError:
        return []
    before = set(bound_addresses())
    context = Context()
    try:
        rclpy.init(context=context)
        node = rclpy.create_node("tmaze_doctor_sockets", context=context)
        try:
            return [a for a in bound_addresses() if a not in before]
        finally:
            node.destroy_node()
    finally:
        context.try_shutdown()


def check_mujoco() -> Check:
    """MuJoCo imports and the maze model compiles."""
    try:
        import mujoco

        from tmaze_sim.mjcf import build_model

        m = build_model()
    except Exception as exc:  # any failure here is a broken install; report it, don't crash
        return Check(
            "mujoco", False, f"MuJoCo model does not compile: {exc}", "pip install 'mujoco>=4,<5'"
        )
    return Check(
        "mujoco",
        True,
        f"MuJoCo {mujoco.__version__}: maze model compiles ({m.ngeom} geoms)",
    )


def check_ament_index() -> Check:
    """The ament index finds tmaze, as `ros2 run` and launch files need."""
    try:
        from ament_index_python.packages import get_package_prefix

        prefix = get_package_prefix("tmaze")
    except Exception as exc:  # PackageNotFoundError or a missing ament_index_python
        return Check(
            "ament",
            False,
            f"ament index does not see tmaze: {exc}",
            "install the package without -e (pip install .; an editable install has no "
            "share/ files) or colcon build and source install/setup.bash, "
            "or add its prefix to AMENT_PREFIX_PATH",
        )
    return Check("ament", True, f"ament index sees tmaze at {prefix}")


def check_disk(path: str = ".") -> Check:
    """Room for bags, checkpoints and reports in the working directory."""
    free = shutil.disk_usage(path).free
    return Check(
        "disk",
        free >= MIN_FREE_DISK,
        f"{free / 1024**3:.1f} GiB free in {os.path.abspath(path)}",
        f"free at least {MIN_FREE_DISK / 1024**3:.0f} GiB",
    )


CHECKS: tuple[Callable[[], Check], ...] = (
    check_python,
    check_discovery,
    check_dds,
    check_mujoco,
    check_ament_index,
    check_disk,
)


def run_check(fn: Callable[[], Check]) -> Check:
    """One check; a check that raises counts as failed, with the exception as its detail."""
    try:
        return fn()
    except Exception as exc:
        name = fn.__name__.removeprefix("check_")
        return Check(
            name,
            False,
            f"{type(exc).__name__}: {exc}",
            "an unexpected error: reinstall (pip install .) and report it if it stays",
        )


def run_doctor() -> int:
    """Print the report; exit status 0 when every check passes."""
    failed = 0
    for fn in CHECKS:
        c = run_check(fn)
        failed += not c.ok
        print(f"[{' OK ' if c.ok else 'FAIL'}] {c.name:9s} {c.detail}", flush=True)
        if not c.ok:
            print(f"       fix: {c.fix}", flush=True)
    print("doctor: all checks passed" if not failed else f"doctor: {failed} check(s) failed")
    return 1 if failed else 0
