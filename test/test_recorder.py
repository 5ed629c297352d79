"""The bag recorder: a lockstep recording equals the demo bag, a SIGKILL loses at most the last
second, SIGTERM finishes the file, and an existing bag is not overwritten unless asked."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from lockstep_nodes import lockstep_nodes  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.duration import Duration  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from rosbags.rosbag2 import Reader  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from timeouts import scaled  # noqa: E402

from tmaze_analysis.bag import (  # noqa: E402
    BagError,
    BagWriter,
    read_bag,
    typestore,
    write_trial_bag,
)
from tmaze_contract import scene  # noqa: E402
from tmaze_contract import topics as tp  # noqa: E402
from tmaze_evolver.ga import initial_population  # noqa: E402
from tmaze_ros.nodes.recorder_node import (  # noqa: E402
    DEFAULT_TOPICS,
    LogTime,
    Recorder,
    SimClock,
    log_time_kind,
    topic_specs,
)
from tmaze_study.demo import run_demo_trials  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
DT_NS = 64_000_000
RECORDER = "import sys; from tmaze_ros.nodes.recorder_node import main; sys.exit(main())"


pytestmark = pytest.mark.slow  # recorder processes and ROS graphs


def spin_until(executor, predicate, timeout=10.0):
    deadline = time.monotonic() + scaled(timeout)
    while time.monotonic() < deadline and not predicate():
        executor.spin_once(timeout_sec=0.02)
    return predicate()


def start_recorder(output: Path, *params: str) -> subprocess.Popen:
    args = [sys.executable, "-c", RECORDER, "--ros-args", "-p", f"output:={output}"]
    for p in params:
        args += ["-p", p]
    return subprocess.Popen(
        args,
        cwd=REPO,
        env={**os.environ, "PYTHONPATH": str(REPO)},
        stderr=subprocess.PIPE,
        text=True,
    )


def log_times(bag: Path) -> dict[str, list[int]]:
    """Every message's log time per topic, in file order."""
    times: dict[str, list[int]] = {}
    with Reader(bag) as reader:
        for connection, t, _ in reader.messages():
            times.setdefault(connection.topic, []).append(t)
    return times


def test_lockstep_recording_equals_the_demo_bag(ros_context, tmp_path):
    """SimNode + ControllerNode + Recorder in lockstep against ``tmaze demo``'s bag of the same
    genome, seed and steps: the same arrays and events, and the same log times, except that the
    live simulator also publishes the readings after the last command (and the controller
    answers them), one extra message per per-step topic at the end, which the reader drops."""
    genome = initial_population(1, 7150, np.random.default_rng(8), scale=0.5)[0]
    seed, steps = 7, 120  # this genome leaves home (a lap_start event) at step 35
    demo = run_demo_trials(genome, np.array([seed]), steps, nthread=1, progress=False)
    demo_bag = write_trial_bag(tmp_path / "demo", demo.trial(0))

    sim, ctl = lockstep_nodes(ros_context, genome, seed, steps)
    recorder = Recorder(ros_context, str(tmp_path / "live"))
    ex = SingleThreadedExecutor(context=ros_context)
    for n in (sim.node, ctl.node, recorder.node):
        ex.add_node(n)
    try:
        matched = lambda: (  # noqa: E731
            sim.node.count_subscribers("ps0") >= 2
            and sim.node.count_subscribers("/task/events") >= 2
            and sim.node.count_subscribers("/clock") >= 1
            and ctl.node.count_subscribers("/rnn/activity") >= 1
            and ctl.node.count_subscribers("/wheel_velocities") >= 2
        )
        assert spin_until(ex, matched)
        t0 = time.perf_counter()
        sim.start_episode(seed)
        assert spin_until(ex, lambda: not sim.running, timeout=30)
        # the controller's answer to the last readings, then stop
        answered = lambda: recorder.message_counts[tp.ACTIVITY_TOPIC] == steps + 1  # noqa: E731
        assert spin_until(ex, answered, timeout=5)
        print(f"live: {steps} steps in {time.perf_counter() - t0:.2f} s")
    finally:
        recorder.close()
        ex.shutdown()
        ctl.destroy()
        sim.node.destroy_node()

    (live,) = read_bag(tmp_path / "live")
    (want,) = read_bag(demo_bag)
    assert live.n_steps == want.n_steps == steps and live.complete
    for name in ("time", "pose", "twist", "bin", "activity", "wheel"):
        assert np.array_equal(getattr(live, name), getattr(want, name)), name
    # Sim time runs on across the live graph's episodes; a demo episode starts at 0.
    start = live.events[0]["stamp_ns"]
    assert np.array_equal(live.stamp_ns, want.stamp_ns + start) and live.stamp_ns[0] == start
    assert [e["event"] for e in want.events] == ["episode_start", "lap_start", "episode_end"]
    # The reflex runs in the controller node, so the sim's episode_end cannot report how often
    # it acted; the demo (one process) does. Every other field is the same.
    *before, end = want.events[1:]
    end = {k: v for k, v in end.items() if k != "reflex_active_fraction"}
    assert live.events == [{**want.events[0], "stamp_ns": start}, *before, end]
    assert (live.fitness, live.reward_sequence) == (want.fitness, want.reward_sequence)

    live_times, want_times = log_times(tmp_path / "live"), log_times(demo_bag)
    assert live_times.pop("/cmd_vel", []) == []
    assert live_times.keys() == want_times.keys()
    # The maze is published when the doors move, and recorded at the latest time seen then.
    assert live_times.pop(scene.MARKERS_TOPIC) and want_times.pop(scene.MARKERS_TOPIC)
    for topic, times in want_times.items():
        shifted = [t + start for t in times]
        if topic not in (tp.EVENTS_TOPIC, scene.TF_STATIC_TOPIC):
            shifted.append(start + steps * DT_NS)  # the readings after the last command
        assert live_times[topic] == shifted, topic


def test_the_reader_does_not_depend_on_arrival_order_at_a_shared_log_time(tmp_path, caplog):
    """A recorder may receive an episode's first readings before its episode_start, and the
    readings after its last command after its episode_end: the episodes read the same."""

    def odom(stamp: int, x: float) -> bytes:
        msg = Odometry()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 10**9)
        msg.pose.pose.position.x = x
        msg.pose.pose.orientation.w = 1.0
        return serialize_message(msg)

    def event(**e) -> bytes:
        return serialize_message(String(data=json.dumps(e)))

    def write(path: Path, readings_first: bool) -> Path:
        with BagWriter(path, [tp.ODOM_TOPIC, tp.EVENTS_TOPIC]) as bag:
            for episode, t0 in enumerate((DT_NS, 5 * DT_NS)):
                start = event(event="episode_start", step=0, seed=episode, stamp_ns=t0)
                first = odom(t0, 10.0 * episode)
                order = [(tp.ODOM_TOPIC, first), (tp.EVENTS_TOPIC, start)]
                for topic, msg in order if readings_first else order[::-1]:
                    bag.write(topic, msg, t0)
                bag.write(tp.ODOM_TOPIC, odom(t0 + DT_NS, 10.0 * episode + 1), t0 + DT_NS)
                end = event(event="episode_end", step=2, steps=2, seed=episode)
                last = odom(t0 + 2 * DT_NS, -1.0)  # the readings after the 2nd (last) command
                order = [(tp.EVENTS_TOPIC, end), (tp.ODOM_TOPIC, last)]
                for topic, msg in order if readings_first else order[::-1]:
                    bag.write(topic, msg, t0 + 2 * DT_NS)
        return path

    for readings_first in (True, False):
        episodes = read_bag(write(tmp_path / f"bag{readings_first}", readings_first))
        assert [e.pose[:, 0].tolist() for e in episodes] == [[0.0, 1.0], [10.0, 11.0]]
        assert [e.stamp_ns[0] for e in episodes] == [DT_NS, 5 * DT_NS]
    assert "outside every episode" not in caplog.text


class Publisher:
    """A test node that plays a simulator: /clock, /odom and /task/events, step by step."""

    def __init__(self, context):
        self.node = rclpy.create_node("fake_sim", context=context)
        self.clock = self.node.create_publisher(
            Clock, "/clock", QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
        )
        self.odom = self.node.create_publisher(Odometry, "/odom", 100)
        self.events = self.node.create_publisher(String, "/task/events", 100)
        self.ex = SingleThreadedExecutor(context=context)
        self.ex.add_node(self.node)

    def matched(self) -> bool:
        pubs = (self.clock, self.odom, self.events)
        return all(p.get_subscription_count() >= 1 for p in pubs)

    def event(self, **event) -> None:
        self.events.publish(String(data=json.dumps(event)))

    def start_episode(self) -> None:
        """The event, with no wait: the recorder may get step 0's readings first."""
        self.event(event="episode_start", step=0, seed=3, stamp_ns=0)

    def start_acknowledged(self) -> None:
        """The event and step 0, acknowledged by every subscriber: ``matched`` is this side's
        view of discovery, and the recorder's side may lag it (a volatile subscription gets only
        what is sent once it has matched the publisher, and the publisher's history again)."""
        self.start_episode()
        self.step(0)
        assert self.events.wait_for_all_acked(Duration(seconds=scaled(10)))
        assert self.odom.wait_for_all_acked(Duration(seconds=scaled(10)))

    def step(self, k: int) -> None:
        t = k * DT_NS
        clock = Clock()
        clock.clock.sec, clock.clock.nanosec = divmod(t, 10**9)
        self.clock.publish(clock)
        odom = Odometry()
        odom.header.stamp = clock.clock
        odom.pose.pose.position.x = float(k)
        odom.pose.pose.orientation.w = 1.0
        self.odom.publish(odom)

    def destroy(self) -> None:
        self.ex.shutdown()
        self.node.destroy_node()


SIM_TOPICS = "topics:=['/clock', '/odom', '/task/events']"


@pytest.fixture
def publisher(ros_context):
    pub = Publisher(ros_context)
    yield pub
    pub.destroy()


def test_sigkill_loses_at_most_the_last_second(publisher, tmp_path):
    recorder = start_recorder(tmp_path / "killed", SIM_TOPICS)
    try:
        assert spin_until(publisher.ex, publisher.matched, timeout=15), recorder.stderr
        publisher.start_acknowledged()
        sent = [time.monotonic()]  # wall time of each step's publication (step 0 acknowledged)
        start = time.monotonic()
        while time.monotonic() - start < 3.0:
            publisher.step(len(sent))
            sent.append(time.monotonic())
            time.sleep(0.004)
        recorder.send_signal(signal.SIGKILL)
        killed = time.monotonic()
        assert recorder.wait(scaled(5)) == -signal.SIGKILL
    finally:
        recorder.kill()
        recorder.wait()

    (episode,) = read_bag(tmp_path / "killed")
    assert not episode.complete
    n = episode.n_steps
    assert episode.pose[:, 0].tolist() == [float(k) for k in range(n)]
    assert np.array_equal(episode.stamp_ns, DT_NS * np.arange(n))
    older = sum(t < killed - 1.0 for t in sent)  # published more than a second before the kill
    lost_s = killed - sent[n - 1] if n else float("inf")
    print(f"{len(sent)} steps sent, {n} recorded; lost the last {lost_s:.2f} s")
    assert older <= n <= len(sent)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_sigint_and_sigterm_finish_the_bag(publisher, tmp_path, sig):
    recorder = start_recorder(tmp_path / "bag", SIM_TOPICS)
    try:
        assert spin_until(publisher.ex, publisher.matched, timeout=15), recorder.stderr
        publisher.start_episode()
        for k in range(50):
            publisher.step(k)
        publisher.event(event="episode_end", step=50, steps=50, seed=3)
        assert publisher.odom.wait_for_all_acked(Duration(seconds=scaled(10)))
        assert publisher.events.wait_for_all_acked(Duration(seconds=scaled(10)))
        recorder.send_signal(sig)  # acknowledged is in the recorder's queue: it writes them
        assert recorder.wait(scaled(10)) == 0, recorder.stderr.read()
    finally:
        recorder.kill()
        recorder.wait()

    with Reader(tmp_path / "bag") as reader:  # indexed: summary and footer written
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts["/odom"] == 50 and counts["/task/events"] == 2
    (episode,) = read_bag(tmp_path / "bag")
    assert episode.complete and not episode.truncated and episode.n_steps == 50


def test_a_recorder_starved_of_cpu_mid_episode_loses_no_step(ros_context, tmp_path):
    """The recorder stopped outright (SIGSTOP) for a second in the middle of a lockstep episode,
    as a loaded machine can starve it; lockstep does not wait for it. The publishers keep 1000
    messages (topics.PUBLISHER_QUEUE_DEPTH) and announce them every 0.1 s (the Fast DDS profile),
    so it is sent again what it missed at once, and the bag has every step of every topic. With
    rclpy's depth of 10 it lost the steps of the pause; with 1000 and Fast DDS's 3 s heartbeat,
    some topics came no further before the episode's end."""
    genome = initial_population(1, 7150, np.random.default_rng(8), scale=0.5)[0]
    seed, steps, paused_at = 7, 600, 150
    sim, ctl = lockstep_nodes(ros_context, genome, seed, steps)
    ex = SingleThreadedExecutor(context=ros_context)
    for n in (sim.node, ctl.node):
        ex.add_node(n)
    recorder = start_recorder(tmp_path / "bag")
    try:
        # every topic's recorder subscription matched (the controller's too where it has one)
        wanted = {t: 2 for t in (*tp.RANGE_TOPICS, tp.IMU_TOPIC, tp.CAMERA_TOPIC, tp.WHEEL_TOPIC)}
        wanted |= {tp.EVENTS_TOPIC: 2, tp.ODOM_TOPIC: 1, tp.ACTIVITY_TOPIC: 1}
        matched = lambda: all(  # noqa: E731
            sim.node.count_subscribers(t) >= n for t, n in wanted.items()
        )
        assert spin_until(ex, matched, timeout=60)
        start = sim.time_ns
        sim.start_episode(seed)
        at_pause = lambda: sim.time_ns - start >= paused_at * DT_NS  # noqa: E731
        assert spin_until(ex, at_pause, timeout=60)
        recorder.send_signal(signal.SIGSTOP)
        began = time.monotonic()
        spin_until(ex, lambda: time.monotonic() - began > 1.0, timeout=1.0)
        resumed = (sim.time_ns - start) // DT_NS
        recorder.send_signal(signal.SIGCONT)
        assert spin_until(ex, lambda: not sim.running, timeout=60)
        spin_until(ex, lambda: False, timeout=0.5)  # the controller's last answer out
        recorder.send_signal(signal.SIGINT)
        assert recorder.wait(scaled(30)) == 0, recorder.stderr.read()
    finally:
        recorder.send_signal(signal.SIGCONT)
        recorder.kill()
        recorder.wait()
        ex.shutdown()
        ctl.destroy()
        sim.node.destroy_node()
    print(f"steps {paused_at} to {resumed} ran while the recorder was stopped")

    assert resumed - paused_at > 20, "the graph barely ran during the pause: no case"
    # each step's log time is its stamp: step k of the episode at start + k * DT_NS; from the
    # 20th step on (a subscription matched in the graph may still miss the very first)
    lost = {}
    for topic, times in log_times(tmp_path / "bag").items():
        if topic in (tp.EVENTS_TOPIC, tp.CLOCK_TOPIC, scene.TF_STATIC_TOPIC, scene.MARKERS_TOPIC):
            continue
        missing = sorted(set(range(20, steps + 1)) - {(t - start) // DT_NS for t in times})
        if missing:
            lost[topic] = f"{len(missing)} steps, {missing[0]} to {missing[-1]}"
    assert not lost, f"lost: {lost}"


def test_sigint_first_writes_what_had_reached_the_recorder(ros_context, tmp_path):
    """Messages in the recorder's queue when SIGINT comes are written before the bag is closed:
    a burst of 900 steps, acknowledged (so in the recorder's DDS queue, within its subscription
    depth), then SIGINT at once, while the recorder is still writing them."""
    n = 900
    node = rclpy.create_node("burst", context=ros_context)
    odom = node.create_publisher(Odometry, "/odom", n + 10)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    # every default topic: each /odom costs the recorder a derived /tf too
    recorder = start_recorder(tmp_path / "bag")
    try:
        assert spin_until(ex, lambda: odom.get_subscription_count() >= 1, timeout=15)
        burst = []
        message = Odometry()
        message.pose.pose.orientation.w = 1.0
        for k in range(1, n + 1):
            message.header.stamp.nanosec = k
            burst.append(serialize_message(message))
        odom.publish(burst[0])  # the recorder's side of discovery may lag this side's
        assert odom.wait_for_all_acked(Duration(seconds=scaled(10)))
        for data in burst[1:]:  # serialised beforehand: sent faster than the recorder writes
            odom.publish(data)
        assert odom.wait_for_all_acked(Duration(seconds=scaled(10)))
        recorder.send_signal(signal.SIGINT)
        assert recorder.wait(scaled(10)) == 0, recorder.stderr.read()
    finally:
        recorder.kill()
        recorder.wait()
        ex.shutdown()
        node.destroy_node()

    with Reader(tmp_path / "bag") as reader:
        odom_stamps = [t for c, t, _ in reader.messages() if c.topic == "/odom"]
    assert odom_stamps == list(range(1, n + 1)), f"{len(odom_stamps)} of {n} written"


def test_an_existing_bag_is_kept_unless_overwrite(ros_context, tmp_path):
    existing = tmp_path / "old"
    with BagWriter(existing, [tp.ODOM_TOPIC]):
        pass
    before = sorted((p.name, p.read_bytes()) for p in existing.iterdir())
    refused = subprocess.run(
        [sys.executable, "-c", RECORDER, "--output", str(existing)],
        cwd=REPO,
        env={**os.environ, "PYTHONPATH": str(REPO)},
        capture_output=True,
        text=True,
        timeout=scaled(30),
    )
    assert refused.returncode == 2
    assert "refusing to overwrite" in refused.stderr and str(existing) in refused.stderr
    assert sorted((p.name, p.read_bytes()) for p in existing.iterdir()) == before

    with pytest.raises(BagError, match="refusing to overwrite"):
        Recorder(ros_context, str(existing))
    with Recorder(ros_context, str(existing), ["/odom", "clock"], overwrite=True) as recorder:
        assert recorder.node.get_name() == "tmaze_recorder"
    with Reader(existing) as reader:
        assert sorted(c.topic for c in reader.connections) == ["/clock", "/odom"]


def test_help_needs_no_ros():
    code = (
        "import sys\nfrom tmaze_ros.nodes.recorder_node import main\n"
        "try:\n    main(['--help'])\nexcept SystemExit as e:\n    assert e.code == 0\n"
        "assert 'rclpy' not in sys.modules"
    )
    done = subprocess.run(
        [sys.executable, "-c", code],
        cwd=REPO,
        env={**os.environ, "PYTHONPATH": str(REPO)},
        capture_output=True,
        text=True,
        timeout=scaled(30),
    )
    assert done.returncode == 0, done.stderr
    assert "--ros-args" in done.stdout and "/task/events" in done.stdout


def test_log_times_are_simulation_time_whatever_the_arrival_order():
    """Stamps from the CDR bytes, events at their step's time, the rest at the latest time."""
    ts = typestore()
    t = ts.types

    def cdr(msg, msgtype, little=True):
        return bytes(ts.serialize_cdr(msg, msgtype, little_endian=little))

    def event(**e):
        return cdr(t["std_msgs/msg/String"](data=json.dumps(e)), "std_msgs/msg/String")

    specs = {s.name: s for s in topic_specs(DEFAULT_TOPICS)}
    assert next(iter(specs)) == tp.EVENTS_TOPIC  # subscribed first
    kinds = {name: log_time_kind(spec) for name, spec in specs.items()}
    assert kinds[tp.EVENTS_TOPIC] is LogTime.EVENT and kinds["/cmd_vel"] is LogTime.LATEST
    latest = {"/cmd_vel", *(s.name for s in scene.SCENE_TOPICS)}  # no stamp in front
    assert {kinds[n] for n in latest} == {LogTime.LATEST}
    assert {kinds[n] for n in specs if n not in {tp.EVENTS_TOPIC, *latest}} == {LogTime.STAMP}

    clock = SimClock()
    stamp = t["builtin_interfaces/msg/Time"](sec=3, nanosec=200_000_000)
    for little in (True, False):
        data = cdr(t["rosgraph_msgs/msg/Clock"](clock=stamp), "rosgraph_msgs/msg/Clock", little)
        assert clock.log_time(LogTime.STAMP, data) == 3_200_000_000
    start = event(event="episode_start", step=0, stamp_ns=1_000_000_000)
    assert clock.log_time(LogTime.EVENT, start) == 1_000_000_000
    assert clock.log_time(LogTime.EVENT, event(event="reward", step=5)) == 1_320_000_000
    assert clock.log_time(LogTime.EVENT, event(event="other")) == 3_200_000_000
    assert clock.log_time(LogTime.LATEST, b"") == 3_200_000_000
    with pytest.raises(ValueError, match="cannot record"):
        topic_specs(["/nonsense"])
