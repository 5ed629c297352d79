"""Frames, the maze as markers, and the task replayed offline: what RViz and Foxglove
are given, in bags and live, and the laps a bag without task events still has."""

from __future__ import annotations

import dataclasses
import json
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from timeouts import scaled

from tmaze_analysis.bag import BagWriter, read_bag, typestore, write_trial_bag
from tmaze_contract import scene
from tmaze_contract import topics as tp
from tmaze_controller.genome import load_genome
from tmaze_sim import robot
from tmaze_sim.maze import DEFAULT_MAZE
from tmaze_sim.offline import replay_task
from tmaze_sim.scene import maze_markers, sensor_transforms
from tmaze_study.demo import run_demo_trials

REPO = Path(__file__).resolve().parents[1]
SEED, STEPS = 3, 1850  # the bundled genome's first lap: a reward at step 539, home at 1801


@pytest.fixture(scope="module")
def demo_trial():
    genome = load_genome(REPO / "config/example_genome.json")
    return run_demo_trials(genome, np.array([SEED]), STEPS, nthread=1, progress=False).trial(0)


def yaw_of(q) -> float:
    return 2.0 * np.arctan2(q[2], q[3])


def test_sensor_frames_are_where_the_simulator_puts_the_sensors():
    transforms = {tf.child: tf for tf in sensor_transforms()}
    assert set(transforms) == {
        *tp.RANGE_FRAMES,
        tp.CAMERA_FRAME,
        tp.CAMERA_OPTICAL_FRAME,
        tp.IMU_FRAME,
    }
    # the optical frame hangs off the camera's (REP 103), the rest off the body
    assert transforms[tp.CAMERA_OPTICAL_FRAME].parent == tp.CAMERA_FRAME
    others = set(transforms) - {tp.CAMERA_OPTICAL_FRAME}
    assert {transforms[f].parent for f in others} == {tp.BASE_FRAME}
    for i, frame in enumerate(tp.RANGE_FRAMES):
        tf = transforms[frame]
        assert tf.translation == (*robot.IR_POSITIONS[i], robot.IR_HEIGHT)
        assert yaw_of(tf.rotation) == pytest.approx(np.deg2rad(robot.IR_YAW_DEG[i]))
    assert transforms[tp.CAMERA_FRAME].translation == tuple(robot.CAMERA_POSITION)


def test_maze_markers_show_walls_doors_as_they_stand_landmarks_and_sites():
    closed = np.zeros(len(DEFAULT_MAZE.doors), bool)
    closed[0] = True
    markers = maze_markers(DEFAULT_MAZE, closed)
    by_ns: dict[str, list] = {}
    for m in markers:
        by_ns.setdefault(m.ns, []).append(m)
    assert len(by_ns["walls"]) == len(DEFAULT_MAZE.walls)
    assert len(by_ns["landmarks"]) == len(DEFAULT_MAZE.panels)
    assert len(by_ns["rewards"]) == len(by_ns["reward_labels"]) == 4
    doors = by_ns["doors"]
    assert doors[0].color[3] == 1.0 and {d.color[3] for d in doors[1:]} == {0.15}
    assert "bins" not in by_ns
    bins = [m for m in maze_markers(DEFAULT_MAZE, bins=True) if m.ns == "bins"]
    assert len(bins) == len(DEFAULT_MAZE.bin_centers)


def test_replaying_the_task_over_a_demo_path_gives_its_events(demo_trial):
    """The simulator's task, run offline over the trial's poses, says what the simulator said
    (the trial's last pose is the one before its last command, so the replay has one step less,
    and the reflex fraction, measured in the controller, is not the task's)."""
    replay = replay_task(demo_trial.pose, SEED, max_steps=STEPS)
    *events, end = replay.events
    *want, want_end = demo_trial.events
    assert events == [{k: v for k, v in e.items() if k != "stamp_ns"} for e in want]
    assert [e["event"] for e in events].count("route_completed") == 1
    assert end["steps"] == want_end["steps"] - 1
    same = ("rewards", "repeats", "reward_visits", "routes_completed", "reward_sequence")
    assert {k: end[k] for k in same} == {k: want_end[k] for k in same}
    assert replay.door_closed.shape == (STEPS, len(DEFAULT_MAZE.doors))


def test_a_demo_bag_holds_tf_tf_static_and_the_maze(demo_trial, tmp_path):
    bag = write_trial_bag(tmp_path / "demo", demo_trial)
    ts = typestore()
    got: dict[str, list] = {}
    with Reader(bag) as reader:
        for connection, log_time, raw in reader.messages():
            if connection.topic in (*(s.name for s in scene.SCENE_TOPICS), tp.ODOM_TOPIC):
                msg = ts.deserialize_cdr(raw, connection.msgtype)
                got.setdefault(connection.topic, []).append((log_time, msg))
    (static,) = got[scene.TF_STATIC_TOPIC]
    assert {t.child_frame_id for t in static[1].transforms} == {
        tf.child for tf in sensor_transforms()
    }
    assert len(got[scene.TF_TOPIC]) == len(got[tp.ODOM_TOPIC]) == STEPS
    for (t_tf, tf), (t_odom, odom) in zip(got[scene.TF_TOPIC], got[tp.ODOM_TOPIC], strict=True):
        (transform,) = tf.transforms
        assert t_tf == t_odom
        assert (transform.header.frame_id, transform.child_frame_id) == ("odom", "base_link")
        p, q = odom.pose.pose.position, odom.pose.pose.orientation
        assert (transform.transform.translation.x, transform.transform.translation.y) == (p.x, p.y)
        assert (transform.transform.rotation.z, transform.transform.rotation.w) == (q.z, q.w)
    # the maze at the start, then again whenever a door moved: the lap closes doors
    markers = got[scene.MARKERS_TOPIC]
    assert len(markers) > 2 and markers[0][0] == got[tp.ODOM_TOPIC][0][0]
    first = markers[0][1].markers
    assert all(m.header.frame_id == "odom" for m in first)
    assert {m.ns for m in first} >= {"walls", "doors", "landmarks", "home", "rewards"}


def test_the_live_sim_latches_the_maze_for_a_late_subscriber(ros_context):
    rclpy = pytest.importorskip("rclpy")
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from visualization_msgs.msg import MarkerArray

    from tmaze_ros.nodes.sim_node import SimNode

    sim = SimNode(context=ros_context, parameter_overrides=[Parameter("autostart", value=False)])
    sim.start_episode(0)
    late = rclpy.create_node("viewer", context=ros_context)
    got = []
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    late.create_subscription(MarkerArray, "maze/markers", got.append, latched)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(sim.node)
    ex.add_node(late)
    try:
        deadline = time.monotonic() + scaled(10)
        while not got and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        assert got, "no latched maze markers"
        assert {m.ns for m in got[0].markers} >= {"walls", "doors"}
        assert {m.header.frame_id for m in got[0].markers} == {"odom"}
    finally:
        ex.shutdown()
        late.destroy_node()
        sim.destroy()


FOXGLOVE = REPO / "test" / "foxglove"


def test_foxglove_decoders_read_every_message_of_a_demo_bag(demo_trial, tmp_path):
    """Foxglove's own MCAP reader, .msg parser and CDR decoder (not ours) on a demo bag."""
    if not (FOXGLOVE / "node_modules").is_dir() or shutil.which("node") is None:
        pytest.skip("needs node and `npm install` in test/foxglove")
    bag = write_trial_bag(tmp_path / "demo", demo_trial)
    out = subprocess.run(
        ["node", str(FOXGLOVE / "check.mjs"), str(bag / "demo_0.mcap")],
        capture_output=True,
        text=True,
        check=True,
        timeout=scaled(120),
    )
    decoded = json.loads(out.stdout)
    with Reader(bag) as reader:
        assert decoded["counts"] == {c.topic: c.msgcount for c in reader.connections}
    assert decoded["tf_static_children"] == [tf.child for tf in sensor_transforms()]
    assert "doors" in decoded["marker_namespaces"]


def test_the_foxglove_layout_shows_topics_a_bag_has():
    layout = json.loads((REPO / "config/foxglove_layout.json").read_text())
    panels = layout["configById"]

    def leaves(node):
        return (
            [node] if isinstance(node, str) else [*leaves(node["first"]), *leaves(node["second"])]
        )

    assert sorted(leaves(layout["layout"])) == sorted(panels)
    bag_topics = {*tp.TOPICS, *(s.name for s in scene.SCENE_TOPICS)}
    named = set(panels["3D!scene"]["topics"])
    named.add(panels["Image!camera"]["imageMode"]["imageTopic"])
    named.add(panels["RawMessages!events"]["topicPath"])
    for plot in ("Plot!ranges", "Plot!activity"):
        named |= {p["value"].split(".")[0] for p in panels[plot]["paths"]}
    assert named <= bag_topics, named - bag_topics


def test_a_bag_without_task_events_gets_the_laps_its_events_had(demo_trial, tmp_path):
    """tmaze analyze on a bag whose /task/events were not recorded: the laps, rewards and
    routes come from /odom through the task's rules, as the bag's own events had them."""
    (want,) = read_bag(write_trial_bag(tmp_path / "with", demo_trial))
    silent = dataclasses.replace(demo_trial, events=[])
    (got,) = read_bag(write_trial_bag(tmp_path / "without", silent))

    def laps(events):
        return [{k: v for k, v in e.items() if k != "stamp_ns"} for e in events[1:-1]]

    assert laps(got.events) == laps(want.events) and len(laps(want.events)) >= 3
    assert got.reward_sequence == want.reward_sequence == [2]
    assert (got.rewards, got.routes_completed, got.repeats) == (1, 1, 0)
    # the last pose reads as the readings after the last command, as in a recording
    assert np.array_equal(got.pose, want.pose[:-1]) and got.seed is None


def test_a_namespaced_bag_reads_under_its_namespace(demo_trial, tmp_path):
    demo = write_trial_bag(tmp_path / "demo", demo_trial)
    specs = {
        s.name: dataclasses.replace(s, name=f"/robot1{s.name}")
        for s in scene.DEMO_BAG_TOPICS
        if s.name not in ("/clock", "/tf", "/tf_static")
    }
    with Reader(demo) as reader, BagWriter(tmp_path / "ns", list(specs.values())) as bag:
        for connection, t, data in reader.messages():
            if connection.topic in specs:
                bag.write(specs[connection.topic].name, data, t)
    (want,) = read_bag(demo)
    (got,) = read_bag(tmp_path / "ns", namespace="/robot1")
    assert got.events == want.events and np.array_equal(got.activity, want.activity)
    assert np.array_equal(got.pose, want.pose) and np.array_equal(got.grey, want.grey)
    assert read_bag(tmp_path / "ns") == []  # nothing at the root
