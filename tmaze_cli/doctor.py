"""`tmaze doctor`: one line per thing a user needs, each failure with its fix."""

from __future__ import annotations

import os
import shutil
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

MIN_FREE_DISK = 2 * 1024**3  # a paper-preset study writes about a GiB of bags


@dataclass
class Check:
    name: str
    ok: bool
    detail: str
    fix: str = ""


def check_python() -> Check:
    v = sys.version_info
    ok = (3, 11) <= (v.major, v.minor) <= (3, 12)
    return Check(
        "python",
        ok,
        f"Python {v.major}.{v.minor}.{v.micro}",
        "use Python 3.11 or 3.12 (the ROS 2 Jazzy wheels are built for them)",
    )


def check_dds() -> Check:
    """Two nodes in two separate contexts (two DDS participants) exchange a message and a
    service call."""
    try:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from std_msgs.msg import String
        from std_srvs.srv import Trigger
    except ImportError as exc:  # pragma: no cover - depends on the install
        return Check(
            "rclpy",
            False,
            f"rclpy does not import: {exc}",
            "reinstall: pip install 'ros-jazzy-rclpy[fastrtps]' ros-jazzy-common-interfaces",
        )
    contexts = [Context(), Context()]
    for c in contexts:
        rclpy.init(context=c)
    try:
        a = rclpy.create_node("tmaze_doctor_a", context=contexts[0])
        b = rclpy.create_node("tmaze_doctor_b", context=contexts[1])
        got: list[str] = []
        b.create_subscription(String, "tmaze_doctor/ping", lambda m: got.append(m.data), 10)
        b.create_service(
            Trigger, "tmaze_doctor/check", lambda _req, res: setattr(res, "success", True) or res
        )
        pub = a.create_publisher(String, "tmaze_doctor/ping", 10)
        client = a.create_client(Trigger, "tmaze_doctor/check")
        execs = [SingleThreadedExecutor(context=c) for c in contexts]
        execs[0].add_node(a)
        execs[1].add_node(b)
        future = None
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline and not (got and future and future.done()):
            if not got:
                pub.publish(String(data="ping"))
            if future is None and client.service_is_ready():
                future = client.call_async(Trigger.Request())
            for e in execs:
                e.spin_once(timeout_sec=0.02)
        ok = bool(got) and future is not None and future.done() and future.result().success
        detail = (
            "rclpy: two nodes exchanged a message and a service call over DDS"
            if ok
            else f"rclpy: message {'received' if got else 'not received'}, "
            f"service {'answered' if future and future.done() else 'not answered'} in 10 s"
        )
        return Check(
            "dds",
            ok,
            detail,
            "check ROS_DOMAIN_ID / ROS_AUTOMATIC_DISCOVERY_RANGE; "
            "a firewall or a full /dev/shm can block Fast DDS",
        )
    finally:
        for c in contexts:
            c.try_shutdown()


def check_discovery_range() -> Check:
    rng = os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "(unset: SUBNET)")
    domain = os.environ.get("ROS_DOMAIN_ID", "0")
    return Check("discovery", True, f"DDS discovery range {rng}, ROS_DOMAIN_ID {domain}")


def check_mujoco() -> Check:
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
        f"MuJoCo {mujoco.__version__}: maze model compiles ({m.ngeom} geoms, {m.nmocap} doors)",
    )


def check_ament_index() -> Check:
    try:
        from ament_index_python.packages import get_package_prefix

        prefix = get_package_prefix("tmaze")
    except Exception as exc:  # PackageNotFoundError or a missing ament_index_python
        return Check(
            "ament",
            False,
            f"ament index does not see tmaze: {exc}",
            "install the package (pip install . or colcon build) and source "
            "install/setup.bash, or add its prefix to AMENT_PREFIX_PATH",
        )
    return Check("ament", True, f"ament index sees tmaze at {prefix}")


def check_disk(path: str = ".") -> Check:
    free = shutil.disk_usage(path).free
    return Check(
        "disk",
        free >= MIN_FREE_DISK,
        f"{free / 1024**3:.1f} GiB free in {os.path.abspath(path)}",
        f"free at least {MIN_FREE_DISK / 1024**3:.0f} GiB",
    )


CHECKS: tuple[Callable[[], Check], ...] = (
    check_python,
    check_dds,
    check_discovery_range,
    check_mujoco,
    check_ament_index,
    check_disk,
)


def run_doctor() -> int:
    """Print the report; exit status 0 when every check passes."""
    failed = 0
    for fn in CHECKS:
        c = fn()
        failed += not c.ok
        print(
            f"[{' OK ' if c.ok else 'FAIL'}] {c.name:9s} {c.detail}"
            + ("" if c.ok else f"\n       fix: {c.fix}")
        )
    print("doctor: all checks passed" if not failed else f"doctor: {failed} check(s) failed")
    return 1 if failed else 0
