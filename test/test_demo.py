"""`tmaze demo`: bags of fast-evaluator trials that rosbags, mcap-ros2 and our reader all read,
holding exactly what the fast evaluator computed."""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader

from tmaze_analysis.bag import read_bags, typestore
from tmaze_cli.main import main
from tmaze_contract import scene
from tmaze_contract import topics as tp
from tmaze_controller.controller import Controller
from tmaze_controller.genome import save_genome
from tmaze_controller.sensors import accelerometer_input, camera_input, proximity_input
from tmaze_evolver.fast import FastEvaluator
from tmaze_evolver.ga import initial_population
from tmaze_study.demo import agent_names, demo_trial_seeds

TRIALS, STEPS, SEED = 2, 150, 4
DT_NS = 64_000_000


def moving_genome() -> np.ndarray:
    """A random genome (the GA's initial scale) whose robot drives up the stem within 300 steps."""
    return initial_population(3, 7150, np.random.default_rng(0), scale=0.3)[2]


class InMemory:
    """The fast evaluator's own run of the demo trials, every step kept by its on_step hook."""

    def __init__(self, genome: np.ndarray, ablation: str = "none") -> None:
        self.rows: dict[str, list[list[np.ndarray]]] = {
            k: [[] for _ in range(TRIALS)] for k in ("pose", "wheel", "ranges", "accel", "image")
        }
        self.events: list[list[dict[str, Any]]] = [[] for _ in range(TRIALS)]
        self.outcomes, self.policy = FastEvaluator(ablation=ablation).run(
            genome[None], demo_trial_seeds(SEED, TRIALS), STEPS, self.hook, ablation_seed=SEED
        )

    def hook(self, step, ids, readings, wheels, events) -> None:
        for j, i in enumerate(ids):
            assert len(self.rows["pose"][i]) == step
            self.rows["pose"][i].append(readings.pose[j])
            self.rows["wheel"][i].append(wheels[j])
            self.rows["ranges"][i].append(readings.ranges[j])
            self.rows["accel"][i].append(readings.accel[j])
            self.rows["image"][i].append(readings.image[j])
        for row, event in events:
            self.events[row].append(event)

    def array(self, name: str, i: int) -> np.ndarray:
        return np.array(self.rows[name][i])


@pytest.fixture(scope="module")
def genome_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return save_genome(tmp_path_factory.mktemp("genome") / "walker.npy", moving_genome())


@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory: pytest.TempPathFactory, genome_file: Path) -> Path:
    out = tmp_path_factory.mktemp("demo") / "bags"
    argv = ["demo", "--genome", str(genome_file), "--trials", str(TRIALS), "--steps", str(STEPS)]
    assert main([*argv, "--seed", str(SEED), "--out", str(out), "--quiet"]) == 0
    return out


@pytest.fixture(scope="module")
def fast() -> InMemory:
    return InMemory(moving_genome())


def expected_counts(n_events: int, counted: Counter[str]) -> dict[str, int]:
    """Every topic once a step but the events, /tf_static once, and the maze at least once
    (again whenever a door moved)."""
    counts = dict.fromkeys([*tp.TOPICS, scene.TF_TOPIC], STEPS)
    counts[tp.EVENTS_TOPIC] = n_events
    counts[scene.TF_STATIC_TOPIC] = 1
    counts[scene.MARKERS_TOPIC] = max(counted[scene.MARKERS_TOPIC], 1)
    return counts


def test_layout_and_seeds(demo_dir: Path) -> None:
    assert sorted(p.name for p in demo_dir.iterdir()) == ["trial_000", "trial_001"]
    assert sorted(p.name for p in (demo_dir / "trial_001").iterdir()) == [
        "metadata.yaml",
        "trial_001_0.mcap",
    ]
    assert demo_trial_seeds(SEED, TRIALS).tolist() == [4000, 4001]


def test_rosbags_decodes_every_message(demo_dir: Path, fast: InMemory) -> None:
    ts = typestore()
    for i, bag in enumerate(sorted(demo_dir.iterdir())):
        counts: Counter[str] = Counter()
        with Reader(bag) as reader:
            assert {c.topic: c.msgtype for c in reader.connections} == {
                s.name: s.msgtype for s in (*tp.TOPICS.values(), *scene.SCENE_TOPICS)
            }
            for connection, log_time, raw in reader.messages():
                msg = ts.deserialize_cdr(raw, connection.msgtype)
                counts[connection.topic] += 1
                assert log_time % DT_NS == 0
                if hasattr(msg, "header"):
                    assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == log_time
        # the task events of the run, framed by episode_start and episode_end
        assert counts == expected_counts(len(fast.events[i]) + 2, counts)


def test_mcap_ros2_decodes_every_message(demo_dir: Path, fast: InMemory) -> None:
    for i, bag in enumerate(sorted(demo_dir.iterdir())):
        counts: Counter[str] = Counter()
        with (bag / f"{bag.name}_0.mcap").open("rb") as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            assert reader.get_header().profile == "ros2"
            for _, channel, _, decoded in reader.iter_decoded_messages():
                assert decoded is not None
                counts[channel.topic] += 1
        assert counts == expected_counts(len(fast.events[i]) + 2, counts)


def test_metadata_matches_file(demo_dir: Path, genome_file: Path) -> None:
    for i, bag in enumerate(sorted(demo_dir.iterdir())):
        info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        assert info["version"] == 9 and info["storage_identifier"] == "mcap"
        with Reader(bag) as reader:
            actual = Counter(c.topic for c, _, _ in reader.messages())
        listed = {
            t["topic_metadata"]["name"]: t["message_count"]
            for t in info["topics_with_message_count"]
        }
        assert listed == dict(actual)
        assert info["message_count"] == sum(actual.values()) == info["files"][0]["message_count"]
        assert info["starting_time"]["nanoseconds_since_epoch"] == 0
        # events of the last step come at STEPS * dt, after the last recorded step
        assert info["duration"]["nanoseconds"] == STEPS * DT_NS
        custom = info["custom_data"]
        assert yaml.safe_load(custom["agent"]) == "walker"
        assert yaml.safe_load(custom["trial"]) == i
        assert yaml.safe_load(custom["trial_seed"]) == SEED * 1000 + i
        assert yaml.safe_load(custom["genome"]) == str(genome_file.resolve())


def test_read_back_equals_the_fast_evaluator(demo_dir: Path, fast: InMemory) -> None:
    trials = read_bags(demo_dir)
    assert len(trials) == TRIALS
    for i, t in enumerate(trials):
        outcome = fast.outcomes[i]
        assert t.seed == outcome.seed == SEED * 1000 + i
        assert t.complete and not t.truncated
        assert t.n_steps == outcome.steps == STEPS
        np.testing.assert_array_equal(t.stamp_ns, DT_NS * np.arange(STEPS))
        pose = fast.array("pose", i)
        np.testing.assert_array_equal(t.pose[:, :2], pose[:, :2])
        # yaw travels as a quaternion: equal up to rounding, modulo a turn
        dyaw = np.angle(np.exp(1j * (t.pose[:, 2] - pose[:, 2])))
        assert np.abs(dyaw).max() < 1e-12
        np.testing.assert_array_equal(t.wheel, fast.array("wheel", i))
        assert t.fitness == outcome.fitness
        assert t.reward_sequence == outcome.reward_sequence
        assert t.metadata["agent"] == "walker"
        assert [e["event"] for e in t.events] == [
            "episode_start",
            *(e["event"] for e in fast.events[i]),
            "episode_end",
        ]
        assert t.events[1:-1] == fast.events[i]
        assert t.events[-1] == {"event": "episode_end", "step": STEPS, **outcome.to_dict()}
        assert t.events[0] == {"event": "episode_start", "step": 0, "seed": t.seed, "stamp_ns": 0}
        # the robot drives: the pose is not a constant
        assert np.ptp(t.pose[:, 1]) > 0.05


def test_activities_are_the_networks(demo_dir: Path, fast: InMemory) -> None:
    """Every recorded activity row is what the controller computes from that step's readings
    (an N = 1 controller, as the ROS node runs), and the last is the evaluator's last."""
    trials = read_bags(demo_dir)
    for i, t in enumerate(trials):
        controller = Controller(moving_genome())
        expected, commands = [], []
        for ranges, accel, image in zip(
            fast.array("ranges", i), fast.array("accel", i), fast.array("image", i), strict=True
        ):
            wheels, activity = controller.step(
                proximity_input(ranges[None]),
                accelerometer_input(accel[None]),
                camera_input(image[None]),
            )
            expected.append(activity[0])
            commands.append(wheels[0])
        np.testing.assert_array_equal(t.activity, np.array(expected))
        np.testing.assert_array_equal(t.wheel, np.array(commands))
        np.testing.assert_array_equal(t.activity[-1], fast.policy.activities[i])


def test_ablated_demo_equals_the_ablated_evaluator(tmp_path: Path, genome_file: Path) -> None:
    out = tmp_path / "vision"
    argv = ["demo", "--genome", str(genome_file), "--trials", str(TRIALS), "--steps", str(STEPS)]
    argv += ["--seed", str(SEED), "--ablation", "vision", "--out", str(out), "--quiet"]
    assert main(argv) == 0
    fast = InMemory(moving_genome(), ablation="vision")
    for i, t in enumerate(read_bags(out)):
        np.testing.assert_array_equal(t.wheel, fast.array("wheel", i))
        np.testing.assert_array_equal(t.pose[:, :2], fast.array("pose", i)[:, :2])
        assert t.metadata["ablation"] == "vision"


def test_refuses_to_overwrite(demo_dir: Path, genome_file: Path, capsys) -> None:
    argv = ["demo", "--genome", str(genome_file), "--trials", "1", "--steps", "5"]
    assert main([*argv, "--out", str(demo_dir), "--quiet"]) == 2
    assert "--overwrite" in capsys.readouterr().err


def test_agent_names_tell_files_apart() -> None:
    assert agent_names(["a/best.npy"]) == ["best"]
    assert agent_names(["x/run_0/best_genome.npy", "x/run_1/best_genome.npy"]) == [
        "run_0-best_genome",
        "run_1-best_genome",
    ]
    with pytest.raises(ValueError, match="twice"):
        agent_names(["a/g.npy", "a/g.npy"])
