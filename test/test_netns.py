"""A peer in a network namespace of its own (loopback only, made here with `unshare -n`) cannot
reach the nodes: it discovers none of them, receives none of their messages, finds none of their
services, and what it publishes reaches nobody here.

The nodes keep every socket on 127.0.0.1 (tmaze_contract.env), and each network namespace has a
loopback of its own, so this holds for any peer on this machine outside the nodes' namespace.
The probe's own second node is its control: DDS works inside the namespace, it just finds no
one. Needs root (or an unprivileged user namespace) for `unshare -n`; CI runs the whole suite in
such a namespace already, and this test nests one more inside it.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time

import pytest
from timeouts import scaled, wait_until

rclpy = pytest.importorskip("rclpy")
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import qos_profile_sensor_data  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from std_msgs.msg import String  # noqa: E402

pytestmark = pytest.mark.slow

LISTEN_S = 8.0  # how long the probe listens: discovery over loopback takes 0 to 2.5 s here
PROBE = """
import json, sys, time
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String
from std_srvs.srv import Trigger
from tmaze_contract.env import apply_defaults
apply_defaults()
rclpy.init()
probe, control = rclpy.create_node("netns_probe"), rclpy.create_node("netns_control")
got = {"clock": 0, "events": 0}
probe.create_subscription(Clock, "/clock", lambda m: got.__setitem__("clock", got["clock"] + 1),
                          qos_profile_sensor_data)  # /clock is best-effort
probe.create_subscription(String, "/task/events",
                          lambda m: got.__setitem__("events", got["events"] + 1), 10)
out = probe.create_publisher(String, "/netns_probe", 10)
client = probe.create_client(Trigger, "/tmaze_sim/reset_episode")
ex = SingleThreadedExecutor()
ex.add_node(probe)
ex.add_node(control)
end = time.monotonic() + float(sys.argv[1])
while time.monotonic() < end:
    out.publish(String(data="from another namespace"))
    ex.spin_once(timeout_sec=0.05)
print(json.dumps({"nodes": sorted(probe.get_node_names()), "got": got,
                  "service": client.service_is_ready()}))
"""


def unshare_works() -> str | None:
    """Why a nested network namespace cannot be made here, None if it can."""
    if not shutil.which("unshare") or not shutil.which("ip"):
        return "needs unshare and ip (util-linux, iproute2)"
    try:
        made = subprocess.run(
            ["unshare", "-n", "sh", "-c", "ip link set lo up"],
            capture_output=True,
            text=True,
            timeout=scaled(10),
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"unshare -n failed: {exc}"
    if made.returncode:
        return f"unshare -n is not permitted here (root needed): {made.stderr.strip()}"
    return None


def run_probe(ex: SingleThreadedExecutor, isolated: bool) -> dict:
    """The probe's findings, run in a network namespace of its own or in this one (``ex``, this
    side's executor, spins meanwhile)."""
    command = [sys.executable, "-c", PROBE, str(LISTEN_S)]
    if isolated:
        command = ["unshare", "-n", "sh", "-c", 'ip link set lo up && exec "$0" "$@"', *command]
    probe = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    end = time.monotonic() + scaled(60) + LISTEN_S
    while probe.poll() is None and time.monotonic() < end:
        ex.spin_once(timeout_sec=0.05)
    out, err = probe.communicate(timeout=scaled(10))
    assert probe.returncode == 0, err
    return json.loads(out.strip().splitlines()[-1])


def test_a_peer_in_another_network_namespace_reaches_no_node(ros_context, tmp_path):
    if why := unshare_works():
        pytest.skip(why)
    log = (tmp_path / "sim.log").open("wb")
    sim = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys; from tmaze_ros.nodes.start import sim_node; sys.exit(sim_node())",
            "--ros-args",
            "-p",
            "lockstep:=false",
        ],
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    here = rclpy.create_node("netns_listener", context=ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(here)
    heard: list[str] = []
    here.create_subscription(String, "/netns_probe", lambda m: heard.append(m.data), 10)
    clocks: list[Clock] = []
    here.create_subscription(Clock, "/clock", clocks.append, qos_profile_sensor_data)
    try:
        # control, in this namespace: the node is up and its events reach a peer here
        up = wait_until(
            lambda: "tmaze_sim" in here.get_node_names() and clocks,
            60,
            step=lambda: ex.spin_once(timeout_sec=0.05),
        )
        assert up, (tmp_path / "sim.log").read_text()
        # control: the same probe in this namespace finds the node, its messages and its
        # service, and is heard here (so the probe's silence below is the namespace's doing)
        seen = run_probe(ex, isolated=False)
        print(f"the probe in this network namespace saw {seen}")
        assert "tmaze_sim" in seen["nodes"] and seen["got"]["clock"] > 0, seen
        assert seen["service"] is True and heard, seen
        heard.clear()
        seen = run_probe(ex, isolated=True)
        print(f"the probe in its own network namespace saw {seen}")
        assert "netns_control" in seen["nodes"], seen  # DDS works in there
        assert "tmaze_sim" not in seen["nodes"] and "netns_listener" not in seen["nodes"], seen
        assert seen["got"] == {"clock": 0, "events": 0}, seen
        assert seen["service"] is False, seen
        assert heard == [], heard[:3]
        assert sim.poll() is None, (tmp_path / "sim.log").read_text()
    finally:
        sim.terminate()
        sim.wait(timeout=scaled(10))
        log.close()
        ex.shutdown()
        here.destroy_node()
