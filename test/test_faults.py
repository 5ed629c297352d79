"""Runs and bags that survive: the fault test (SIGKILL to evolution, the recorder and
the ROS evaluator at random moments, several times), split recordings and `tmaze bag recover`,
and a recorder started before the simulator keeping the first episode.

The kill moments are drawn from a generator whose seed each test prints, so a failure can be
replayed (FAULT_SEED=<seed>).
"""

from __future__ import annotations

import csv
import logging
import os
import random
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from bag_progress import recorded_counts
from timeouts import scaled

from tmaze_analysis.bag import BagWriter, read_bag, recover_bag, typestore, write_trial_bag
from tmaze_cli.main import main as tmaze
from tmaze_contract import scene
from tmaze_contract import topics as tp
from tmaze_evolver.fast import FastEvaluator
from tmaze_evolver.ga import initial_population
from tmaze_evolver.run import TIMING_COLUMNS, run_evolution
from tmaze_evolver.run_directory import CSV_NAME
from tmaze_study.demo import run_demo_trials

REPO = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(REPO)}
GENOME = initial_population(1, 7150, np.random.default_rng(8), scale=0.5)[0]
DT_NS = 64_000_000


pytestmark = pytest.mark.slow  # processes killed at random moments


def fault_rng(name: str) -> random.Random:
    seed = int(os.environ.get("FAULT_SEED") or random.SystemRandom().randrange(2**32))
    print(f"{name}: FAULT_SEED={seed}")
    return random.Random(seed)


def rows(run_dir: Path) -> list[dict[str, str]]:
    with open(run_dir / CSV_NAME, newline="") as f:
        return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in csv.DictReader(f)]


def n_rows(run_dir: Path) -> int:
    try:
        return max(0, len((run_dir / CSV_NAME).read_text().splitlines()) - 1)
    except OSError:
        return 0


def kill_after_rows(proc: subprocess.Popen, run_dir: Path, k: int, rng: random.Random) -> int:
    """SIGKILL once generations.csv has k rows, a random moment (0-150 ms) later; returns the
    rows written by then (the process may have finished first)."""
    deadline = time.monotonic() + scaled(60)
    while n_rows(run_dir) < k and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(rng.uniform(0.0, 0.15))
    proc.send_signal(signal.SIGKILL)
    proc.wait(scaled(10))
    return n_rows(run_dir)


def assert_no_temporaries(directory: Path) -> None:
    assert not [p.name for p in directory.rglob("*.tmp")]


# ------------------------------------------------------------------------------------ evolution

EVOLVE = [
    sys.executable,
    "-c",
    "import sys; from tmaze_cli.main import main; sys.exit(main())",
    "evolve",
    "--preset",
    "smoke",
    "--generations",
    "14",
    "--population",
    "8",
    "--steps",
    "60",
    "--seed",
    "4",
    "--threads",
    "1",
]


def test_evolution_killed_at_random_moments_resumes_bit_identical(tmp_path):
    rng = fault_rng("evolution")
    out, run_dir = tmp_path / "killed", tmp_path / "killed" / "run_0"
    kills = 0
    resume: list[str] = []
    while kills < 3:
        proc = subprocess.Popen(
            [*EVOLVE, "--out", str(out), *resume],
            env=ENV,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        k = n_rows(run_dir) + rng.randint(1, 3)
        kill_after_rows(proc, run_dir, k, rng)
        kills += 1
        resume = ["--resume"]
    done = subprocess.run(
        [*EVOLVE, "--out", str(out), "--resume"], env=ENV, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    reference = subprocess.run(
        [*EVOLVE, "--out", str(tmp_path / "whole")], env=ENV, capture_output=True, text=True
    )
    assert reference.returncode == 0, reference.stderr
    whole = tmp_path / "whole" / "run_0"
    assert rows(run_dir) == rows(whole) and len(rows(whole)) == 14
    for name in ("best_genome.npy", "best_genome.json"):
        assert (run_dir / name).read_bytes() == (whole / name).read_bytes(), name
    assert_no_temporaries(out)


# ------------------------------------------------------------------------------------- recorder


class Stream:
    """A simulator-like publisher: /clock, /odom (x = step) and episode events."""

    def __init__(self, context):
        import rclpy
        from nav_msgs.msg import Odometry
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import String

        self.types = (Odometry, Clock, String)
        self.node = rclpy.create_node("stream", context=context)
        self.odom = self.node.create_publisher(Odometry, "odom", 10)
        self.clock = self.node.create_publisher(
            Clock, "/clock", QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
        )
        self.events = self.node.create_publisher(String, "task/events", 10)
        self.ex = SingleThreadedExecutor(context=context)
        self.ex.add_node(self.node)

    def subscribers(self) -> set[tuple[str, bytes]]:
        """(topic, endpoint GID) of every subscription to the stream's topics."""
        return {
            (topic, bytes(info.endpoint_gid))
            for topic in ("/odom", "/clock", "/task/events")
            for info in self.node.get_subscriptions_info_by_topic(topic)
        }

    def matched_anew(self, before: set[tuple[str, bytes]]) -> bool:
        """Whether a subscriber not in ``before`` (a killed recorder's endpoints outlive it
        until their lease ends) is matched on all three topics."""
        new = {topic for topic, _ in self.subscribers() - before}
        return len(new) == 3

    def event(self, text: str) -> None:
        self.events.publish(self.types[2](data=text))

    def step(self, k: int) -> None:
        odom_type, clock_type, _ = self.types
        sec, nanosec = divmod(k * DT_NS, 10**9)
        clock = clock_type()
        clock.clock.sec, clock.clock.nanosec = sec, nanosec
        self.clock.publish(clock)
        odom = odom_type()
        odom.header.stamp = clock.clock
        odom.pose.pose.position.x = float(k)
        odom.pose.pose.orientation.w = 1.0
        self.odom.publish(odom)


def spin_until(executor, predicate, timeout=15.0) -> bool:
    deadline = time.monotonic() + scaled(timeout)
    while time.monotonic() < deadline and not predicate():
        executor.spin_once(timeout_sec=0.02)
    return predicate()


def start_recorder(output: Path, *params: str) -> subprocess.Popen:
    args = [
        sys.executable,
        "-c",
        "import sys; from tmaze_ros.nodes.recorder_node import main; sys.exit(main())",
        "--ros-args",
        "-p",
        f"output:={output}",
    ]
    for p in params:
        args += ["-p", p]
    return subprocess.Popen(args, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def recording(stream: Stream, bag: Path, timeout: float = 20.0) -> bool:
    """Publish a warm-up event until the recorder has written one (its metadata.yaml, rewritten
    every flush, counts it): it is spinning, so the episode's first steps are not lost to a
    recorder still starting up (a publisher sends nothing of its history to a subscriber that
    joins late)."""
    deadline = time.monotonic() + scaled(timeout)
    while time.monotonic() < deadline:
        stream.event('{"event": "warm-up"}')
        spin_until(stream.ex, lambda: False, timeout=0.1)
        if sum(recorded_counts(bag).values()):
            return True
    return False


def open_everywhere(bag: Path) -> int:
    """Open the bag with rosbags and every .mcap file with mcap's indexed reader; the number of
    messages each sees (they must agree)."""
    from mcap.reader import make_reader
    from rosbags.rosbag2 import Reader

    with Reader(bag) as reader:
        seen_by_rosbags = sum(1 for _ in reader.messages())
    seen_by_mcap = 0
    for file in sorted(bag.glob("*.mcap")):
        with file.open("rb") as stream:
            mcap_reader = make_reader(stream)
            assert mcap_reader.get_summary() is not None, file
            seen_by_mcap += sum(1 for _ in mcap_reader.iter_messages())
    assert seen_by_rosbags == seen_by_mcap
    return seen_by_rosbags


def test_recorder_killed_at_random_moments_loses_at_most_a_second(ros_context, tmp_path):
    """Each time: a recorder splitting every 4 s of sim time (a new file every 0.25 s of wall
    time here), SIGKILL after 1.5-3 s, `tmaze bag recover`, then rosbags, mcap and our reader
    open the bag, and what was published more than a second before the kill is in it."""
    rng = fault_rng("recorder")
    stream = Stream(ros_context)
    try:
        for attempt in range(3):
            bag = tmp_path / f"killed{attempt}"
            before = stream.subscribers()
            recorder = start_recorder(
                bag, "topics:=['/clock', '/odom', '/task/events']", "max_bag_duration:=4.0"
            )
            try:
                assert spin_until(stream.ex, lambda b=before: stream.matched_anew(b))
                assert recording(stream, bag), recorder.stderr
                stream.event('{"event": "episode_start", "step": 0, "seed": 1, "stamp_ns": 0}')
                sent: list[float] = []
                run_for = rng.uniform(1.5, 3.0)
                start = time.monotonic()
                while time.monotonic() - start < run_for:
                    stream.step(len(sent))
                    sent.append(time.monotonic())
                    time.sleep(0.004)
                recorder.send_signal(signal.SIGKILL)
                killed = time.monotonic()
                assert recorder.wait(scaled(5)) == -signal.SIGKILL
            finally:
                recorder.kill()
                recorder.wait()
            assert tmaze(["bag", "recover", str(bag)]) == 0
            assert len(list(bag.glob("*.mcap"))) >= 3  # split while recording
            assert open_everywhere(bag) > 0
            (episode,) = read_bag(bag)
            n = episode.n_steps
            assert episode.pose[:, 0].tolist() == [float(k) for k in range(n)]
            older = sum(t < killed - 1.0 for t in sent)
            lost_s = killed - sent[n - 1] if n else float("inf")
            print(f"kill {attempt}: {len(sent)} steps sent, {n} kept; the last {lost_s:.2f} s lost")
            assert older <= n <= len(sent)
            assert_no_temporaries(bag)
    finally:
        stream.ex.shutdown()
        stream.node.destroy_node()


# -------------------------------------------------------------------------------- ROS evaluator

ROS_CONFIG = {"population": 4, "trials": 1, "max_steps": 40, "generations": 5, "seed": 2}


def start_evolver(out: Path, resume: bool, log: Path) -> subprocess.Popen:
    args = [
        sys.executable,
        "-c",
        "import sys; from tmaze_ros.nodes.evolver_node import main; sys.exit(main())",
        "--ros-args",
        "-p",
        "preset:=smoke",
        "-p",
        "backend:=ros",
        "-p",
        "autostart:=true",
        "-p",
        f"out_dir:={out}",
        "-p",
        f"resume:={'true' if resume else 'false'}",
    ]
    for k, v in ROS_CONFIG.items():
        args += ["-p", f"{k}:={v}"]
    with log.open("w") as stderr:
        return subprocess.Popen(args, env=ENV, stdout=subprocess.DEVNULL, stderr=stderr)


def test_ros_evaluator_killed_at_random_moments_resumes_bit_identical(ros_context, tmp_path):
    """The ROS back-end's process (evolver_node) killed mid-generation, mid-episode: the sim and
    controller stay up, and the resumed evolution equals the fast evaluator's, row for row."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from tmaze_evolver.config import evolution_config
    from tmaze_ros.nodes.controller_node import ControllerNode
    from tmaze_ros.nodes.sim_node import SimNode

    rng = fault_rng("ros evaluator")
    sim = SimNode(context=ros_context, parameter_overrides=[Parameter("autostart", value=False)])
    ctl = ControllerNode(context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(sim.node)
    executor.add_node(ctl.node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    out, run_dir = tmp_path / "ros", tmp_path / "ros" / "run_0"
    try:
        for kill in range(2):
            proc = start_evolver(out, kill > 0, tmp_path / f"evolver{kill}.log")
            kill_after_rows(proc, run_dir, n_rows(run_dir) + 1, rng)
        log = tmp_path / "evolver.log"
        proc = start_evolver(out, True, log)
        deadline = time.monotonic() + scaled(60)
        while n_rows(run_dir) < ROS_CONFIG["generations"] and time.monotonic() < deadline:
            assert proc.poll() is None, log.read_text()
            time.sleep(0.05)
        proc.terminate()
        proc.wait(scaled(10))
        assert n_rows(run_dir) == ROS_CONFIG["generations"], log.read_text()
    finally:
        executor.shutdown()
        thread.join(timeout=scaled(5))
        sim.node.destroy_node()
        ctl.destroy()
    config = evolution_config("smoke", ROS_CONFIG)
    run_evolution(config, tmp_path / "fast", FastEvaluator(nthread=1), progress=False)
    assert rows(run_dir) == rows(tmp_path / "fast" / "run_0")
    assert_no_temporaries(out)


# ----------------------------------------------------------------- split files, recovery, reader


def test_a_split_bag_cut_mid_chunk_is_recovered_keeping_every_whole_chunk(tmp_path):
    demo = run_demo_trials(GENOME, np.array([7]), 300, nthread=1, progress=False)
    whole = write_trial_bag(tmp_path / "whole", demo.trial(0))
    from rosbags.rosbag2 import Reader

    with Reader(whole) as reader:
        messages = [(c.topic, t, d) for c, t, d in reader.messages()]
    writer = BagWriter(
        tmp_path / "live", scene.DEMO_BAG_TOPICS, chunk_size=64 * 1024, max_duration_s=5.0
    )
    kept = len(messages) * 2 // 3
    for topic, t, data in messages[:kept]:
        writer.write(topic, data, t)
    writer.flush()  # what a SIGKILL now leaves: every flushed chunk, no summary in the last file
    shutil.copytree(tmp_path / "live", tmp_path / "killed")
    writer.close()
    killed = tmp_path / "killed"
    files = sorted(killed.glob("*.mcap"))
    assert len(files) == 3  # 12.8 s of messages, a file per 5 s
    with files[-1].open("ab") as f:
        f.write(b"\x06" + bytes(40))  # and half a chunk record after it
    from mcap.reader import make_reader

    with files[-1].open("rb") as f, pytest.raises(Exception):  # noqa: B017
        make_reader(f).get_summary()
    report = recover_bag(killed)
    assert [r.recovered for r in report] == [False, False, True] and report[-1].lost_bytes == 41
    assert open_everywhere(killed) == kept
    (trial,) = read_bag(killed)
    assert trial.n_steps == len({t for topic, t, _ in messages[:kept] if topic == tp.ODOM_TOPIC})
    assert recover_bag(killed)[-1].recovered is False  # finished now


def test_a_recording_begun_mid_episode_is_not_a_trial_and_the_reader_says_why(tmp_path, caplog):
    demo = run_demo_trials(GENOME, np.array([7]), 40, nthread=1, progress=False)
    whole = write_trial_bag(tmp_path / "whole", demo.trial(0))
    from rosbags.rosbag2 import Reader

    late = BagWriter(tmp_path / "late", scene.DEMO_BAG_TOPICS)
    with Reader(whole) as reader:
        for connection, t, data in reader.messages():
            text = ""
            if connection.topic == tp.EVENTS_TOPIC:
                text = typestore().deserialize_cdr(data, connection.msgtype).data
            if t >= 10 * DT_NS or "episode_start" in text:  # the start announced again, late
                late.write(connection.topic, data, t)
    late.close()
    with caplog.at_level(logging.WARNING):
        assert read_bag(tmp_path / "late") == []
    assert "recording began after the episode did" in caplog.text
    assert len(read_bag(whole)) == 1


def test_a_recorder_started_before_the_simulator_keeps_the_first_episode(ros_context, tmp_path):
    """Failure 5: sim_node announced episode_start from its constructor, before discovery had
    matched the recorder, and the bag read as 0 trials. The recorder is stopped once its bag
    holds everything the sim published, not after a fixed second."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from std_msgs.msg import String

    from tmaze_ros.nodes.controller_node import ControllerNode
    from tmaze_ros.nodes.sim_node import SimNode

    recorder = start_recorder(tmp_path / "bag")
    try:
        line = recorder.stderr.readline().decode()  # "recording 16 topics to ..."
        assert "recording" in line, line
        # This process has discovered the recorder's participant before the sim exists, as a
        # recorder started first would have been on an unloaded machine: under load, discovery
        # between two processes can take longer than the sim's settle time. The probe lives on
        # until the sim has been made: rmw_fastrtps destroys a context's DDS participant with
        # its last node, and a new one has to discover the recorder again (seconds, under load,
        # after the sim has started its episode with only the controller listening).
        probe = rclpy.create_node("probe", context=ros_context)
        assert spin_until(
            SingleThreadedExecutor(context=ros_context),
            lambda: (
                probe.count_subscribers("task/events") > 0 and probe.count_subscribers("odom") > 0
            ),
            timeout=scaled(30),
        )
        events: list[str] = []  # what the sim announces, as a subscriber sees it
        watch = rclpy.create_node("watch", context=ros_context)
        watch.create_subscription(String, "task/events", lambda m: events.append(m.data), 100)
        sim = SimNode(
            context=ros_context,
            parameter_overrides=[
                Parameter("max_steps", value=60),
                Parameter("trial_seed", value=3),
            ],
        )
        ctl = ControllerNode(
            context=ros_context, parameter_overrides=[Parameter("genome", value=GENOME.tolist())]
        )
        probe.destroy_node()  # the participant is kept by the sim's and controller's nodes
        executor = SingleThreadedExecutor(context=ros_context)
        for node in (sim.node, ctl.node, watch):
            executor.add_node(node)
        bag = tmp_path / "bag"

        def all_recorded() -> bool:
            counts = recorded_counts(bag)
            return (
                any('"episode_end"' in e for e in events)
                and counts.get(tp.EVENTS_TOPIC, 0) >= len(events)
                and counts.get(tp.ODOM_TOPIC, 0) >= 61  # 60 steps and the readings after them
            )

        try:
            assert spin_until(executor, lambda: sim.last_outcome is not None, timeout=30)
            assert spin_until(executor, all_recorded, timeout=30), recorded_counts(bag)
        finally:
            executor.shutdown()
            sim.node.destroy_node()
            ctl.destroy()
            watch.destroy_node()
        recorder.send_signal(signal.SIGINT)
        assert recorder.wait(scaled(10)) == 0
    finally:
        recorder.kill()
        recorder.wait()
    (trial,) = read_bag(tmp_path / "bag")
    assert trial.complete and trial.n_steps == 60 and trial.seed == 3
