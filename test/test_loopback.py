"""Loopback means loopback: by default every socket of a tmaze node (and of this test session's
own DDS participant) is bound to 127.0.0.0/8, read from the sockets' own addresses in
/proc/net; ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET, the one switch, opens the graph."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from timeouts import scaled

from tmaze_contract import env as ros_env
from tmaze_contract.sockets import beyond_loopback, bound_addresses

rclpy = pytest.importorskip("rclpy")

REPO = Path(__file__).resolve().parents[1]
SIM = "import sys; from tmaze_ros.nodes.sim_node import main; sys.exit(main())"


pytestmark = pytest.mark.slow  # node processes and their sockets


def test_the_parser_reads_a_known_socket():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        assert ("udp", "127.0.0.1", port) in bound_addresses(os.getpid())
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("0.0.0.0", 0))
        assert beyond_loopback(bound_addresses(os.getpid()))


def test_defaults_choose_the_loopback_profile_unless_widened():
    env: dict[str, str] = {}
    ros_env.apply_defaults(env)
    assert ros_env.loopback_only(env) and env[ros_env.RANGE] == "SYSTEM_DEFAULT"
    again = dict(env)
    ros_env.apply_defaults(again)  # a child process applying them again changes nothing
    assert again == env
    for widened in ({ros_env.RANGE: "SUBNET"}, {ros_env.PROFILES: "/mine.xml"}):
        env = dict(widened)
        ros_env.apply_defaults(env)
        assert not ros_env.loopback_only(env)


def _start_sim(env: dict[str, str]) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-c", SIM, "--ros-args", "-p", "autostart:=false"],
        cwd=REPO,
        env={**env, "PYTHONPATH": str(REPO)},
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


def _sockets_once_up(proc: subprocess.Popen) -> list[tuple[str, str, int]]:
    """The node's sockets once its participant has opened its unicast ports."""
    deadline = time.monotonic() + scaled(20)
    previous: list[tuple[str, str, int]] = []
    while time.monotonic() < deadline:
        assert proc.poll() is None, "the node exited"
        found = bound_addresses(proc.pid)
        # up once it has its unicast ports and opens no more (the same for half a second)
        if sum(1 for a in found if a[0] == "udp") >= 3 and sorted(found) == sorted(previous):
            return found
        previous = found
        time.sleep(0.5)
    raise AssertionError("the node opened no DDS sockets")


@pytest.mark.parametrize("widen", [False, True])
def test_a_node_binds_nothing_beyond_loopback_unless_the_switch_is_set(widen):
    # A fresh shell: none of tmaze's defaults applied yet (conftest applied them to this one).
    env = {k: v for k, v in os.environ.items() if k not in (ros_env.RANGE, ros_env.PROFILES)}
    if widen:
        env[ros_env.RANGE] = "SUBNET"
    proc = _start_sim(env)
    try:
        found = _sockets_once_up(proc)
    finally:
        proc.terminate()
        proc.wait(timeout=scaled(10))
    if widen:
        assert beyond_loopback(found), found
    else:
        assert found and not beyond_loopback(found), found


def test_this_sessions_participant_is_on_loopback_and_talks_to_a_node(ros_context):
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String

    node = rclpy.create_node("loopback_probe", context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    got = []
    node.create_subscription(String, "task/events", got.append, 10)
    proc = _start_sim({k: v for k, v in os.environ.items() if k != ros_env.RANGE})
    try:
        deadline = time.monotonic() + scaled(20)
        while time.monotonic() < deadline and not node.count_publishers("task/events"):
            executor.spin_once(timeout_sec=0.1)
        assert node.count_publishers("task/events") == 1  # discovery over loopback works
        udp = [a for a in bound_addresses(os.getpid()) if a[0].startswith("udp")]
        assert udp and not beyond_loopback(udp), udp
    finally:
        proc.terminate()
        proc.wait(timeout=scaled(10))
        executor.shutdown()
        node.destroy_node()


OWN_PROFILE = (
    '<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">'
    '<participant profile_name="mine" is_default_profile="true"><rtps/></participant></profiles>'
)


def _doctor_discovery(env: dict[str, str]) -> tuple[int, str]:
    done = subprocess.run(
        [sys.executable, "-m", "tmaze_cli.main", "doctor"],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=scaled(300),
    )
    lines = done.stdout.splitlines()
    at = next(i for i, line in enumerate(lines) if "] discovery" in line)
    return done.returncode, "\n".join(lines[at : at + 2])


@pytest.mark.parametrize("profile", ["missing", "not-xml", "own-binding-every-interface"])
def test_the_doctor_checks_the_sockets_a_participant_binds(tmp_path, profile):
    """It reported "loopback only" from the settings while the nodes listened on every
    interface (a missing or broken profile file: Fast DDS's defaults)."""
    env = {k: v for k, v in os.environ.items() if k not in (ros_env.RANGE, ros_env.PROFILES)}
    path = tmp_path / "profile.xml"
    if profile == "not-xml":
        path.write_text("<profiles>")
    elif profile == "own-binding-every-interface":
        path.write_text(OWN_PROFILE)
    env[ros_env.PROFILES] = str(path)
    status, report = _doctor_discovery(env)
    assert status != 0 and report.startswith("[FAIL] discovery"), report
    if profile == "own-binding-every-interface":
        assert "beyond loopback" in report and "0.0.0.0" in report, report
    else:
        assert str(path) in report and "fix:" in report, report


def test_the_doctor_reads_the_loopback_sockets_by_default():
    env = {k: v for k, v in os.environ.items() if k not in (ros_env.RANGE, ros_env.PROFILES)}
    _, report = _doctor_discovery(env)
    assert report.startswith("[ OK ] discovery loopback only"), report
    assert "/proc/net" in report


def test_a_node_refuses_a_missing_profile_file_instead_of_binding_everywhere(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != ros_env.RANGE}
    env[ros_env.PROFILES] = str(tmp_path / "missing.xml")
    done = subprocess.run(
        [sys.executable, "-c", SIM],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=scaled(120),
    )
    assert done.returncode == 2, done.stderr
    (line,) = done.stderr.strip().splitlines()
    assert "missing.xml: cannot be read" in line and ros_env.PROFILES in line
