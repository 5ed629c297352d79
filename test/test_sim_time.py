"""Sim time: sim_node publishes /clock and never runs on it; in lockstep a controller
that joins late, or restarts, picks the loop up."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")
from rclpy.clock import ClockType  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from timeouts import scaled  # noqa: E402

from tmaze_controller.genome import load_genome  # noqa: E402
from tmaze_ros.nodes.controller_node import ControllerNode  # noqa: E402
from tmaze_ros.nodes.sim_node import CONTROL_PERIOD_NS, SimNode  # noqa: E402

GENOME = load_genome(Path(__file__).resolve().parents[1] / "config/example_genome.json")


def spin(executor, seconds=None, until=None, deadline=30.0):
    end = time.monotonic() + (seconds if seconds is not None else scaled(deadline))
    while time.monotonic() < end and not (until and until()):
        executor.spin_once(timeout_sec=0.01)


def test_a_free_running_sim_on_use_sim_time_keeps_its_real_time_factor(ros_context):
    sim = SimNode(
        context=ros_context,
        parameter_overrides=[
            Parameter("lockstep", value=False),
            Parameter("use_sim_time", value=True),
            Parameter("autostart", value=False),
        ],
    )
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(sim.node)
    try:
        assert {t.clock.clock_type for t in sim.node.timers} == {ClockType.STEADY_TIME}
        sim.start_episode(0)
        start_ns, wall = sim.time_ns, time.monotonic()
        spin(ex, seconds=1.0)
        simulated = (sim.time_ns - start_ns) / 1e9
        # at most real time (a loaded machine only slows it); on its own clock it ran 38.7x
        assert 0 < simulated <= 1.5 * (time.monotonic() - wall) + CONTROL_PERIOD_NS / 1e9
    finally:
        ex.shutdown()
        sim.destroy()


def test_a_late_and_a_restarted_controller_pick_up_the_lockstep_loop(ros_context):
    sim = SimNode(
        context=ros_context,
        parameter_overrides=[
            Parameter("use_sim_time", value=True),
            Parameter("autostart", value=False),
        ],
    )
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(sim.node)
    steps = lambda: int(sim.sim.task.steps[0])  # noqa: E731
    try:
        sim.start_episode(0)  # step 0's readings go out to nobody
        spin(ex, seconds=0.3)
        for _ in range(2):  # a controller joins late; then a new one replaces it
            ctl = ControllerNode(
                context=ros_context,
                parameter_overrides=[
                    Parameter("genome", value=GENOME.tolist()),
                    Parameter("use_sim_time", value=True),
                ],
            )
            ex.add_node(ctl.node)
            before = steps()
            spin(ex, until=lambda b=before: steps() >= b + 20)
            assert steps() >= before + 20, "the loop did not pick up"
            ex.remove_node(ctl.node)
            ctl.destroy()
    finally:
        ex.shutdown()
        sim.destroy()


def test_sim_node_logs_its_start_its_episodes_and_its_end():
    """A lone free-running sim_node starts an episode by itself (after 5 s without listeners)."""
    proc = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys; from tmaze_ros.nodes.sim_node import main; sys.exit(main())",
            "--free-running",
            "--real-time-factor",
            "10",
            "--ros-args",
            "-p",
            "max_steps:=5",
        ],
        env=os.environ,
        stderr=subprocess.PIPE,
        text=True,
    )
    lines = []
    try:
        for line in proc.stderr:
            lines.append(line)
            if "episode 1 ended" in line:
                break
        proc.send_signal(signal.SIGINT)
        lines += proc.communicate(timeout=scaled(30))[1].splitlines()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    text = "".join(lines)
    for said in (
        "simulator up: free-running at 10x",
        "episode 1 started: seed 0",
        "episode 1 ended after 5 steps",
        "simulator down after 1 episodes",
    ):
        assert said in text, text
