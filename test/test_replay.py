"""`tmaze replay`: a demo bag played into a live lockstep controller of the same genome
gives back the bag's network activity bit for bit."""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from timeouts import scaled  # noqa: E402

from tmaze_analysis.bag import read_bag, write_trial_bag  # noqa: E402
from tmaze_controller.genome import load_genome  # noqa: E402
from tmaze_ros.nodes.controller_node import ControllerNode  # noqa: E402
from tmaze_ros.replay import Player  # noqa: E402
from tmaze_study.demo import run_demo_trials  # noqa: E402

GENOME = load_genome(Path(__file__).resolve().parents[1] / "config/example_genome.json")
STEPS = 60


def test_a_replayed_bag_drives_a_live_controller_as_it_was_driven(ros_context, tmp_path):
    demo = run_demo_trials(GENOME, np.array([2]), STEPS, nthread=1, progress=False)
    bag = write_trial_bag(tmp_path / "demo", demo.trial(0))
    (want,) = read_bag(bag)
    ctl = ControllerNode(
        context=ros_context, parameter_overrides=[Parameter("genome", value=GENOME.tolist())]
    )
    player = rclpy.create_node("player", context=ros_context)
    got = []
    player.create_subscription(JointState, "rnn/activity", got.append, STEPS + 10)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(ctl.node)
    ex.add_node(player)
    stop = threading.Event()

    def spin():
        while not stop.is_set():
            ex.spin_once(timeout_sec=0.02)

    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    try:
        replay = Player(player, bag)
        sensors = [p for t, p in replay.publishers.items() if t.startswith(("/ps", "/imu", "/cam"))]
        matched = lambda: (  # noqa: E731
            all(p.get_subscription_count() for p in sensors)
            and ctl.node.count_subscribers("rnn/activity") >= 1
        )
        deadline = time.monotonic() + scaled(20)
        while not matched() and time.monotonic() < deadline:
            time.sleep(0.02)
        counts = replay.play(rate=2.0)
        while len(got) < STEPS and time.monotonic() < deadline:
            time.sleep(0.02)
    finally:
        stop.set()
        spinner.join()
        ex.shutdown()
        player.destroy_node()
        ctl.destroy()
    assert counts["/camera/image_raw"] == STEPS and "/rnn/activity" not in counts
    assert np.array_equal(np.array([m.position for m in got]), want.activity)


def test_tmaze_replay_plays_two_bags_in_a_row_into_one_controller_bit_for_bit(
    ros_context, tmp_path
):
    """The command itself, two bags of different trials into one lockstep controller: each
    starts from the same first stamp, so the second is only bit for bit if the controller was
    reset before its episode start came."""
    demo = run_demo_trials(GENOME, np.array([2, 7]), STEPS, nthread=1, progress=False)
    bags = [write_trial_bag(tmp_path / f"demo{i}", demo.trial(i)) for i in range(2)]
    want = [read_bag(b)[0].activity for b in bags]
    ctl = ControllerNode(
        context=ros_context, parameter_overrides=[Parameter("genome", value=GENOME.tolist())]
    )
    got = []
    ctl.node.create_subscription(JointState, "rnn/activity", got.append, 2 * STEPS + 10)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(ctl.node)
    command = [
        sys.executable,
        "-c",
        "import sys; from tmaze_cli.main import main; sys.exit(main())",
    ]
    replay = subprocess.Popen(
        [*command, "replay", *map(str, bags), "--rate", "4"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        deadline = time.monotonic() + scaled(120)
        while replay.poll() is None and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.02)
        while len(got) < 2 * STEPS and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.02)
    finally:
        if replay.poll() is None:
            replay.kill()
        output = replay.communicate()[0]
        ex.shutdown()
        ctl.destroy()
    assert replay.returncode == 0, output
    assert output.count("replayed") == 2 and "not reset" not in output, output
    activity = np.array([m.position for m in got])
    assert activity.shape[0] == 2 * STEPS, output
    assert np.array_equal(activity[:STEPS], want[0])
    assert np.array_equal(activity[STEPS:], want[1])
    assert not np.array_equal(want[0], want[1])
