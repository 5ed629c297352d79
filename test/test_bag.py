"""rosbag2 MCAP bags: written by tmaze, read back by rosbags, mcap-ros2-support and our reader.

No ROS here: these run on a laptop with only the Python packages.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
import types
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader
from timeouts import scaled

from tmaze_analysis.bag import BagError, BagWriter, read_bag, read_bags, typestore, write_trial_bag
from tmaze_analysis.records import TrialRecord
from tmaze_contract import scene
from tmaze_contract import topics as tp
from tmaze_sim.offline import replay_task

REPO = Path(__file__).resolve().parents[1]
DT_NS = 64_000_000
T0_NS = 1_700_000_000_123_000_000

# Type hashes as ROS 2 Jazzy's own interface packages state them (share/<pkg>/msg/<Type>.json).
JAZZY_HASHES = {
    "sensor_msgs/msg/Imu": "RIHS01_"
    "7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b",
    "sensor_msgs/msg/Range": "RIHS01_"
    "b42b62562e93cbfe9d42b82fe5994dfa3d63d7d5c90a317981703f7388adff3a",
    "nav_msgs/msg/Odometry": "RIHS01_"
    "3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0",
}


def stub_bins(xy: np.ndarray) -> np.ndarray:
    """A stand-in for the maze's bins: 0.1 m squares numbered row by row, -1 off the floor."""
    col = np.floor(xy[:, 0] / 0.1).astype(int)
    row = np.floor(xy[:, 1] / 0.1).astype(int)
    inside = (col >= 0) & (col < 16) & (row >= 0) & (row < 12)
    return np.where(inside, row * 16 + col, -1)


def make_trial(n: int = 300, seed: int = 3) -> TrialRecord:
    rng = np.random.default_rng(seed)
    pose = np.column_stack(
        [rng.uniform(-0.1, 1.7, n), rng.uniform(0, 1.25, n), rng.uniform(-np.pi, np.pi, n)]
    )
    ranges = rng.uniform(0.0, 0.1, (n, 8))
    ranges[ranges > tp.RANGE_MAX] = np.inf
    events = [
        {"event": "episode_start", "step": 0, "seed": seed},
        {"event": "reward", "step": n // 4, "arm": 1, "repeat": False},
        {"event": "route_completed", "step": n // 3},
        {"event": "reward", "step": n // 2, "arm": 4, "repeat": False},
        {"event": "lap_start", "step": n // 2 + 1},
        {
            "event": "episode_end",
            "step": n - 1,
            "fitness": 5.0,
            "rewards": 4,
            "repeats": 0,
            "reward_visits": 4,
            "routes_completed": 4,
            "reward_sequence": [1, 4, 3, 2],
        },
    ]
    return TrialRecord(
        seed=seed,
        pose=pose,
        twist=rng.normal(size=(n, 2)),
        ranges=ranges,
        accel=rng.normal(size=(n, 3)) + np.array([0.0, 0.0, 9.81]),
        images=rng.integers(0, 256, (n, 8, 10), dtype=np.uint8),
        wheel=rng.normal(size=(n, 2)),
        activity=rng.uniform(0, 1, (n, 50)),
        events=events,
        t0_ns=T0_NS,
        metadata={"agent": 2, "genome": "best.npy"},
    )


@pytest.fixture(scope="module")
def trial() -> TrialRecord:
    return make_trial()


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory, trial: TrialRecord) -> Path:
    return write_trial_bag(tmp_path_factory.mktemp("bags") / "trial_03", trial)


BAG_TOPICS = {s.name: s for s in scene.DEMO_BAG_TOPICS}


def expected_counts(trial: TrialRecord) -> dict[str, int]:
    counts = dict.fromkeys(BAG_TOPICS, trial.n_steps)
    counts[tp.EVENTS_TOPIC] = len(trial.events)
    counts[scene.TF_STATIC_TOPIC] = 1
    # the maze at step 0 and after every step that opened or closed a door
    doors = replay_task(trial.pose, trial.seed, max_steps=trial.n_steps - 1).door_closed
    counts[scene.MARKERS_TOPIC] = 1 + int((doors[1:] != doors[:-1]).any(axis=1).sum())
    return counts


def header_stamp(topic: str, msg: object) -> object:
    """The stamp a message carries: its header's, the clock's, its first transform's or marker's."""
    if topic == tp.CLOCK_TOPIC:
        return msg.clock
    if topic in (scene.TF_TOPIC, scene.TF_STATIC_TOPIC):
        return msg.transforms[0].header.stamp
    if topic == scene.MARKERS_TOPIC:
        return msg.markers[0].header.stamp
    return msg.header.stamp


def test_layout(bag: Path) -> None:
    assert sorted(p.name for p in bag.iterdir()) == ["metadata.yaml", "trial_03_0.mcap"]


def test_rosbags_reads_every_message(bag: Path, trial: TrialRecord) -> None:
    ts = typestore()
    counts: Counter[str] = Counter()
    with Reader(bag) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == {
            s.name: s.msgtype for s in BAG_TOPICS.values()
        }
        clock = next(c for c in reader.connections if c.topic == tp.CLOCK_TOPIC)
        assert clock.ext.offered_qos_profiles[0].reliability.name == "BEST_EFFORT"
        for connection, log_time, raw in reader.messages():
            msg = ts.deserialize_cdr(raw, connection.msgtype)
            counts[connection.topic] += 1
            if connection.topic == tp.EVENTS_TOPIC:
                continue
            stamp = header_stamp(connection.topic, msg)
            # Header stamps and log times are the same simulation time t_k.
            assert stamp.sec * 1_000_000_000 + stamp.nanosec == log_time
            assert (log_time - T0_NS) % DT_NS == 0
            k = (log_time - T0_NS) // DT_NS
            if connection.topic == "/ps5":
                assert msg.header.frame_id == "ps5"
                assert msg.radiation_type == msg.INFRARED == 1
                assert msg.field_of_view == pytest.approx(0.26)
                assert (msg.min_range, msg.max_range) == (0.0, pytest.approx(0.07))
                assert msg.range == pytest.approx(trial.ranges[k, 5], rel=1e-6)
            elif connection.topic == tp.IMU_TOPIC:
                assert msg.header.frame_id == "imu"
                assert msg.orientation_covariance[0] == msg.angular_velocity_covariance[0] == -1
                accel = msg.linear_acceleration
                assert [accel.x, accel.y, accel.z] == trial.accel[k].tolist()
            elif connection.topic == tp.CAMERA_TOPIC:
                assert (msg.encoding, msg.width, msg.height, msg.step) == ("mono8", 10, 8, 10)
                assert msg.header.frame_id == "camera_optical"
                assert np.array_equal(msg.data.reshape(8, 10), trial.images[k])
            elif connection.topic == tp.ODOM_TOPIC:
                assert (msg.header.frame_id, msg.child_frame_id) == ("odom", "base_link")
                assert msg.twist.twist.linear.x == trial.twist[k, 0]
                assert msg.twist.twist.angular.z == trial.twist[k, 1]
            elif connection.topic == tp.WHEEL_TOPIC:
                assert msg.name == ["left_wheel_joint", "right_wheel_joint"]
                assert np.array_equal(msg.velocity, trial.wheel[k])
            elif connection.topic == tp.ACTIVITY_TOPIC:
                assert msg.name == [f"n{i:02d}" for i in range(50)]
                assert np.array_equal(msg.position, trial.activity[k])
    assert counts == expected_counts(trial)


def test_mcap_ros2_decoder_reads_every_message(bag: Path, trial: TrialRecord) -> None:
    counts: Counter[str] = Counter()
    with (bag / "trial_03_0.mcap").open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary is not None and summary.chunk_indexes
        for schema in summary.schemas.values():
            assert schema.encoding == "ros2msg"
            if schema.name in JAZZY_HASHES:
                # Every dependency's definition follows the type's own, as rosbag2 writes them.
                assert b"\nMSG: std_msgs/Header\n" in schema.data
        for channel in summary.channels.values():
            assert channel.message_encoding == "cdr"
            schema_name = summary.schemas[channel.schema_id].name
            if schema_name in JAZZY_HASHES:
                assert channel.metadata["topic_type_hash"] == JAZZY_HASHES[schema_name]
            qos = yaml.safe_load(channel.metadata["offered_qos_profiles"])
            assert qos == BAG_TOPICS[channel.topic].qos.rosbag2_profiles()
        for _, channel, _, decoded in reader.iter_decoded_messages():
            counts[channel.topic] += 1
            if channel.topic == tp.EVENTS_TOPIC:
                assert decoded.data.startswith("{")
        (meta,) = list(reader.iter_metadata())
        assert meta.name == "rosbag2"
        assert "serialized_metadata" in meta.metadata
    assert counts == expected_counts(trial)


def test_metadata_yaml(bag: Path, trial: TrialRecord) -> None:
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9
    assert info["storage_identifier"] == "mcap"
    assert info["ros_distro"] == "jazzy"
    assert info["relative_file_paths"] == ["trial_03_0.mcap"]
    assert (info["compression_format"], info["compression_mode"]) == ("", "")
    per_topic = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert {k: v["message_count"] for k, v in per_topic.items()} == expected_counts(trial)
    total = sum(expected_counts(trial).values())
    assert info["message_count"] == total
    assert info["starting_time"]["nanoseconds_since_epoch"] == T0_NS
    last = max(T0_NS + (trial.n_steps - 1) * DT_NS, T0_NS + trial.events[-1]["step"] * DT_NS)
    assert info["duration"]["nanoseconds"] == last - T0_NS
    (file_info,) = info["files"]
    assert file_info["path"] == "trial_03_0.mcap"
    assert file_info["message_count"] == total
    odom = per_topic[tp.ODOM_TOPIC]["topic_metadata"]
    assert odom["type"] == "nav_msgs/msg/Odometry"
    assert odom["serialization_format"] == "cdr"
    assert odom["type_description_hash"] == JAZZY_HASHES["nav_msgs/msg/Odometry"]
    (qos,) = odom["offered_qos_profiles"]
    assert (qos["reliability"], qos["durability"], qos["history"]) == (
        "reliable",
        "volatile",
        "unknown",
    )
    assert qos["deadline"] == {"sec": 9223372036, "nsec": 854775807}
    (clock_qos,) = per_topic[tp.CLOCK_TOPIC]["topic_metadata"]["offered_qos_profiles"]
    assert clock_qos["reliability"] == "best_effort"
    assert info["custom_data"] == {"agent": "2", "genome": '"best.npy"'}
    # The counts match the MCAP file's own statistics.
    with (bag / "trial_03_0.mcap").open("rb") as stream:
        stats = make_reader(stream).get_summary().statistics
    assert stats.message_count == total


def test_round_trip(bag: Path, trial: TrialRecord) -> None:
    (episode,) = read_bag(bag, bin_index=stub_bins)
    n = trial.n_steps
    assert episode.seed == 3 and episode.n_steps == n
    assert episode.complete and not episode.truncated
    assert np.array_equal(episode.pose[:, :2], trial.pose[:, :2])
    # yaw goes through a quaternion: equal to within rounding, not bit for bit.
    np.testing.assert_allclose(episode.pose[:, 2], trial.pose[:, 2], rtol=0, atol=1e-12)
    assert np.array_equal(episode.twist, trial.twist)
    assert np.array_equal(episode.activity, trial.activity)
    assert np.array_equal(episode.wheel, trial.wheel)
    # the sensors as the controller read them: float32 ranges (inf kept), grey images
    assert np.array_equal(episode.ranges, trial.ranges.astype(np.float32))
    assert np.array_equal(episode.accel, trial.accel)
    assert np.array_equal(episode.grey, trial.images)
    assert np.array_equal(episode.stamp_ns, T0_NS + DT_NS * np.arange(n))
    np.testing.assert_allclose(episode.time, 0.064 * np.arange(n), atol=1e-12)
    assert np.array_equal(episode.bin, stub_bins(trial.pose[:, :2]))
    assert (episode.bin == -1).any()
    assert episode.events == trial.events
    assert episode.reward_sequence == [1, 4, 3, 2]
    assert (episode.fitness, episode.rewards, episode.repeats) == (5.0, 4, 0)
    assert (episode.reward_visits, episode.routes_completed) == (4, 4)
    assert episode.metadata == {"agent": 2, "genome": "best.npy"}
    assert episode.source.endswith("trial_03_0.mcap")


def test_default_bins_come_from_the_maze(
    bag: Path, trial: TrialRecord, monkeypatch: pytest.MonkeyPatch
) -> None:
    maze = types.ModuleType("tmaze_sim.maze")
    maze.DEFAULT_MAZE = types.SimpleNamespace(bin_index=stub_bins)
    monkeypatch.setitem(sys.modules, "tmaze_sim.maze", maze)
    (episode,) = read_bag(bag)
    assert np.array_equal(episode.bin, stub_bins(trial.pose[:, :2]))


def test_read_bags_walks_a_directory_of_bags(tmp_path: Path) -> None:
    for seed in (5, 6):
        write_trial_bag(tmp_path / f"trial_{seed}", make_trial(40, seed))
    (tmp_path / "notes").mkdir()
    episodes = read_bags(tmp_path, bin_index=stub_bins)
    assert [e.seed for e in episodes] == [5, 6]
    assert [e.seed for e in read_bags([tmp_path / "trial_6"], bin_index=stub_bins)] == [6]
    with pytest.raises(BagError, match="notes"):
        read_bags(tmp_path / "notes")


def test_overwrite_refused(tmp_path: Path) -> None:
    path = tmp_path / "bag"
    write_trial_bag(path, make_trial(20))
    with pytest.raises(BagError, match=str(path)):
        write_trial_bag(path, make_trial(30))
    write_trial_bag(path, make_trial(30), overwrite=True)
    assert read_bag(path, bin_index=stub_bins)[0].n_steps == 30
    other = tmp_path / "not_a_bag"
    other.mkdir()
    (other / "results.json").write_text("{}")
    with pytest.raises(BagError, match="not a bag"):
        BagWriter(other, tp.TOPICS, overwrite=True)
    assert (other / "results.json").exists()


def _joint_state(stamp_ns: int, names: list[str], **arrays: np.ndarray) -> object:
    t = typestore().types
    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    header = t["std_msgs/msg/Header"](
        stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec), frame_id=""
    )
    empty = np.zeros(0)
    fields = {"position": empty, "velocity": empty, "effort": empty, **arrays}
    return t["sensor_msgs/msg/JointState"](header=header, name=names, **fields)


def _odometry(stamp_ns: int, x: float) -> object:
    t = typestore().types
    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    header = t["std_msgs/msg/Header"](
        stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec), frame_id="odom"
    )
    vec = t["geometry_msgs/msg/Vector3"]
    pose = t["geometry_msgs/msg/Pose"](
        position=t["geometry_msgs/msg/Point"](x=x, y=0.5, z=0.0),
        orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
    )
    return t["nav_msgs/msg/Odometry"](
        header=header,
        child_frame_id="base_link",
        pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
        twist=t["geometry_msgs/msg/TwistWithCovariance"](
            twist=t["geometry_msgs/msg/Twist"](
                linear=vec(x=0, y=0, z=0), angular=vec(x=0, y=0, z=0)
            ),
            covariance=np.zeros(36),
        ),
    )


def _event(text: str) -> object:
    return typestore().types["std_msgs/msg/String"](data=text)


def _write_live_step(bag: BagWriter, stamp_ns: int, x: float, delay_ns: int = 1000) -> None:
    """One step as a live graph records it: sensors at t_k, the controller's answer a bit later."""
    bag.write_message(tp.ODOM_TOPIC, _odometry(stamp_ns, x), stamp_ns)
    activity = np.full(50, x)
    bag.write_message(
        tp.ACTIVITY_TOPIC,
        _joint_state(stamp_ns, list(tp.NEURON_NAMES), position=activity),
        stamp_ns + delay_ns,
    )
    bag.write_message(
        tp.WHEEL_TOPIC,
        _joint_state(stamp_ns, list(tp.WHEEL_JOINTS), velocity=np.array([x, -x])),
        stamp_ns + delay_ns,
    )


def test_live_bag_with_several_episodes(tmp_path: Path) -> None:
    """Episodes split at episode_start; a late controller answer stays with its own episode."""
    path = tmp_path / "live"
    step = DT_NS
    with BagWriter(
        path, [tp.ODOM_TOPIC, tp.ACTIVITY_TOPIC, tp.WHEEL_TOPIC, tp.EVENTS_TOPIC]
    ) as bag:
        _write_live_step(bag, 0, 9.0)  # before any episode: ignored
        bag.write_message(
            tp.EVENTS_TOPIC, _event('{"event": "episode_start", "step": 0, "seed": 1}'), step
        )
        for k in range(1, 4):
            _write_live_step(bag, k * step, float(k))
        bag.write_message(
            tp.EVENTS_TOPIC,
            _event('{"event": "episode_end", "step": 3, "fitness": 2.5}'),
            3 * step + 2,
        )
        bag.write_message(tp.ODOM_TOPIC, _odometry(4 * step, 4.0), 4 * step)  # after the end
        bag.write_message(
            tp.EVENTS_TOPIC, _event('{"event": "episode_start", "step": 0, "seed": 2}'), 5 * step
        )
        bag.write_message(tp.EVENTS_TOPIC, _event("not json"), 5 * step)
        # Episode 1's last activity answer arrives only now.
        bag.write_message(
            tp.ACTIVITY_TOPIC,
            _joint_state(3 * step, list(tp.NEURON_NAMES), position=np.full(50, 33.0)),
            5 * step + 1,
        )
        for k in range(6, 8):
            _write_live_step(bag, k * step, float(k))
        bag.write_message(tp.ODOM_TOPIC, _odometry(8 * step, 8.0), 8 * step)  # never answered
    first, second = read_bag(path, bin_index=stub_bins)
    assert (first.seed, first.complete, first.fitness) == (1, True, 2.5)
    assert first.pose[:, 0].tolist() == [1.0, 2.0, 3.0]
    assert first.activity[:, 0].tolist() == [1.0, 2.0, 33.0]
    assert first.wheel[:, 1].tolist() == [-1.0, -2.0, -3.0]
    assert (second.seed, second.complete, second.fitness) == (2, False, None)
    assert second.pose[:, 0].tolist() == [6.0, 7.0, 8.0]
    assert np.isnan(second.activity[2]).all() and np.isnan(second.wheel[2]).all()
    # a bag without sensor topics reads as sensors missing at every step
    assert second.ranges.shape == (3, 8) and np.isnan(second.ranges).all()
    assert second.grey.shape == (3, 8, 10) and np.isnan(second.accel).all()
    np.testing.assert_allclose(second.time, [0.0, 0.064, 0.128])


def test_truncated_file_is_read_to_its_last_complete_chunk(tmp_path: Path) -> None:
    trial = make_trial(3000)
    path = write_trial_bag(tmp_path / "cut", trial)
    mcap_file = path / "cut_0.mcap"
    with mcap_file.open("rb") as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes
    data = mcap_file.read_bytes()
    cut = int(len(data) * 0.6)
    mcap_file.write_bytes(data[:cut])
    whole = [c for c in chunks if c.chunk_start_offset + c.chunk_length <= cut]
    assert 0 < len(whole) < len(chunks)
    end_ns = max(c.message_end_time for c in whole)
    # Steps stamped before the last whole chunk's end are all in; the step at its end may be.
    n_before = int(np.sum(T0_NS + DT_NS * np.arange(trial.n_steps) < end_ns))

    (episode,) = read_bag(path, bin_index=stub_bins)
    assert episode.truncated and not episode.complete
    assert episode.fitness is None
    assert n_before <= episode.n_steps <= n_before + 1 < trial.n_steps
    m = episode.n_steps
    assert np.array_equal(episode.pose[:, :2], trial.pose[:m, :2])
    finite = ~np.isnan(episode.activity[:, 0])
    assert finite[:-1].all()  # only the very last step can lack its controller answer
    assert np.array_equal(episode.activity[finite], trial.activity[:m][finite])


def test_garbage_and_empty_files_raise_bag_error(tmp_path: Path) -> None:
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(np.random.default_rng(0).integers(0, 256, 5000, dtype=np.uint8).tobytes())
    with pytest.raises(BagError, match=r"garbage\.mcap"):
        read_bag(garbage, bin_index=stub_bins)

    path = write_trial_bag(tmp_path / "bag", make_trial(50))
    mcap_file = path / "bag_0.mcap"
    mcap_file.write_bytes(mcap_file.read_bytes()[:300])  # header and a little more
    with pytest.raises(BagError, match=r"bag_0\.mcap.*no message readable"):
        read_bag(path, bin_index=stub_bins)

    mcap_file.write_bytes(b"")
    with pytest.raises(BagError, match=r"bag_0\.mcap"):
        read_bag(path, bin_index=stub_bins)

    with pytest.raises(BagError, match="missing"):
        read_bag(tmp_path / "missing", bin_index=stub_bins)


def test_corrupt_chunk_raises_bag_error(tmp_path: Path) -> None:
    path = write_trial_bag(tmp_path / "bad", make_trial(500))
    mcap_file = path / "bad_0.mcap"
    with mcap_file.open("rb") as stream:
        chunk = make_reader(stream).get_summary().chunk_indexes[1]
    data = bytearray(mcap_file.read_bytes())
    middle = chunk.chunk_start_offset + chunk.chunk_length // 2
    data[middle : middle + 64] = bytes(64)
    mcap_file.write_bytes(bytes(data))
    with pytest.raises(BagError, match=r"bad_0\.mcap.*corrupt"):
        read_bag(path, bin_index=stub_bins)


RECORDER = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    from tmaze_contract import topics as tp
    from tmaze_analysis.bag import BagWriter, typestore

    t = typestore().types
    vec, zeros = t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0), np.zeros(36)
    with BagWriter(sys.argv[1], tp.TOPICS) as bag:
        start = t["std_msgs/msg/String"](data='{"event": "episode_start", "step": 0, "seed": 7}')
        bag.write_message(tp.EVENTS_TOPIC, start, 0)
        k = 0
        t0 = time.monotonic()
        while True:
            stamp = k * 64_000_000
            sec, nanosec = divmod(stamp, 1_000_000_000)
            time_msg = t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)
            header = t["std_msgs/msg/Header"](stamp=time_msg, frame_id="odom")
            pose = t["geometry_msgs/msg/Pose"](
                position=t["geometry_msgs/msg/Point"](x=float(k), y=0.0, z=0.0),
                orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
            )
            odom = t["nav_msgs/msg/Odometry"](
                header=header,
                child_frame_id="base_link",
                pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=zeros),
                twist=t["geometry_msgs/msg/TwistWithCovariance"](
                    twist=t["geometry_msgs/msg/Twist"](linear=vec, angular=vec), covariance=zeros
                ),
            )
            activity = t["sensor_msgs/msg/JointState"](
                header=header,
                name=list(tp.NEURON_NAMES),
                position=np.full(50, float(k)),
                velocity=np.zeros(0),
                effort=np.zeros(0),
            )
            bag.write_message(tp.ODOM_TOPIC, odom, stamp)
            bag.write_message(tp.ACTIVITY_TOPIC, activity, stamp)
            print(k, flush=True)
            k += 1
            time.sleep(max(0.0, t0 + k / RATE - time.monotonic()))
    """
)


@pytest.mark.slow
def test_sigkill_mid_write_loses_at_most_about_a_second(tmp_path: Path) -> None:
    rate = 100  # control steps per second of wall time
    path = tmp_path / "killed"
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]),
    }
    proc = subprocess.Popen(
        [sys.executable, "-c", f"RATE = {rate}\n{RECORDER}", str(path)],
        stdout=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        deadline = time.monotonic() + scaled(60)
        last = -1
        while last < 2.5 * rate and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            last = int(line)
        assert last >= 2.5 * rate, "the recorder did not get going"
        os.kill(proc.pid, signal.SIGKILL)
        # It prints a step once written, so what it printed before dying was written.
        rest = proc.stdout.read().split()
        written = int(rest[-1] if rest else last) + 1
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == -signal.SIGKILL

    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9
    (episode,) = read_bag(path, bin_index=stub_bins)
    assert episode.seed == 7 and not episode.complete
    read = episode.n_steps
    assert 0 < read <= written
    assert np.array_equal(episode.pose[:, 0], np.arange(read))
    assert np.array_equal(episode.activity[:, 7], np.arange(read))
    lost_s = (written - read) / rate
    assert lost_s <= 1.0, f"lost {written - read} steps = {lost_s:.2f} s"
    # metadata.yaml, rewritten at each flush, never claims more than the file holds.
    counts = {
        t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]
    }
    assert counts[tp.ODOM_TOPIC] <= read


def test_trial_record_checks_shapes() -> None:
    trial = make_trial(10)
    with pytest.raises(ValueError, match="activity"):
        TrialRecord(**{**trial.__dict__, "activity": np.zeros((10, 49))})
    with pytest.raises(ValueError, match="step"):
        TrialRecord(**{**trial.__dict__, "events": [{"event": "reward"}]})


def test_unknown_topic_and_closed_writer(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="/cmd_vel"):
        BagWriter(tmp_path / "a", ["/cmd_vel"])
    bag = BagWriter(tmp_path / "b", [tp.CLOCK_TOPIC])
    with pytest.raises(BagError, match="/odom"):
        bag.write(tp.ODOM_TOPIC, b"\x00\x01\x00\x00", 0)
    bag.close()
    with pytest.raises(BagError, match="closed"):
        bag.write(tp.CLOCK_TOPIC, b"\x00\x01\x00\x00", 0)
