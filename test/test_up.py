"""`tmaze up`: the graph comes up and drives episodes through its services."""

import re
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml
from timeouts import scaled

from tmaze_analysis.bag import read_bag
from tmaze_cli.cmd_up import DEFAULT_GENOME, default_genome_path
from tmaze_controller.genome import load_genome, save_genome
from tmaze_evolver.fast import FastEvaluator
from tmaze_evolver.ga import initial_population
from tmaze_sim.task_config import TASK_PRESETS

pytestmark = pytest.mark.slow  # tmaze up: ROS graphs in processes


def _up(*args: str) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "tmaze_cli.main", "up", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=scaled(120))


def test_up_lockstep_runs_episodes_and_prints_their_fitness(tmp_path):
    genome = save_genome(
        tmp_path / "g.npy", initial_population(1, 7150, np.random.default_rng(2))[0]
    )
    for mode in ([], ["--processes"]):
        done = _up("--lockstep", "--episodes", "2", "--steps", "80", "--genome", str(genome), *mode)
        assert done.returncode == 0, done.stderr
        assert "/tmaze_sim" in done.stdout and "/task/events" in done.stdout
        fits = re.findall(r"episode (\d)/2: seed (\d+)\s+fitness (\S+)\s+steps (\d+)", done.stdout)
        assert [(e, s, n) for e, s, _, n in fits] == [("1", "0", "80"), ("2", "1", "80")]


def test_up_runs_the_task_it_is_given_in_and_out_of_process():
    """`--task memory --set ...` reaches the simulator and the controller, as parameters in one
    process and on their command lines with --processes: the fast evaluator's episode in that
    task."""
    genome = Path(__file__).resolve().parents[1] / "config/agents/memory/run_0/agent_genome.json"
    task = replace(TASK_PRESETS["memory"], ir_noise_scale=0.5)
    fast = FastEvaluator(nthread=1, task=task)
    (want,), _ = fast.run(load_genome(genome)[None], np.array([2]), 600)
    line = (
        f"episode 1/1: seed 2  fitness {want.fitness:.3f}  steps {want.steps}  rewards "
        f"{want.rewards}  repeats {want.repeats}  sequence {want.reward_sequence}"
    )
    argv = ["--lockstep", "--episodes", "1", "--seed", "2", "--steps", "600", "--genome"]
    for mode in ([], ["--processes"]):
        done = _up(*argv, str(genome), "--task", "memory", "--set", "ir_noise_scale=0.5", *mode)
        assert done.returncode == 0, done.stderr
        assert line in done.stdout, done.stdout
    done = _up("--episodes", "1", "--set", "repeat_penalty=x")
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        "tmaze up: error: --set repeat_penalty=x: 'x' is not a number"
    ]


def test_up_with_the_bundled_genome(tmp_path):
    done = _up("--lockstep", "--episodes", "1", "--steps", "60")
    assert done.returncode == 0, done.stderr
    assert re.search(r"episode 1/1: seed 0\s+fitness \S+\s+steps 60", done.stdout)


def test_up_records_every_episode_to_its_end(tmp_path):
    """The in-process recorder writes what is still on its way when the last episode ends."""
    done = _up("--lockstep", "--episodes", "2", "--steps", "80", "--record", str(tmp_path / "bag"))
    assert done.returncode == 0, done.stderr
    trials = read_bag(tmp_path / "bag")
    assert [(t.seed, t.n_steps, t.complete) for t in trials] == [(0, 80, True), (1, 80, True)]


def test_the_default_genome_is_found_without_an_ament_index(monkeypatch):
    """An editable install or a checkout on PYTHONPATH has no AMENT_PREFIX_PATH: the checkout's."""
    pytest.importorskip("ament_index_python")
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    path = default_genome_path()
    assert path.name == DEFAULT_GENOME
    load_genome(path)


def test_up_refuses_a_bad_genome(tmp_path):
    bad = tmp_path / "bad.npy"
    np.save(bad, np.zeros(7149))
    done = _up("--episodes", "1", "--genome", str(bad))
    assert done.returncode == 2 and "7150" in done.stderr


def _recording(bag: Path) -> bool:
    """Whether the bag's metadata.yaml (rewritten every 0.5 s) counts messages yet."""
    try:
        info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        return False
    return info["message_count"] > 0


def _finished(bag: Path) -> int:
    """Messages in the bag's files, each read through its summary (a finished file)."""
    from mcap.reader import make_reader

    total = 0
    for file in sorted(bag.glob("*.mcap")):
        with file.open("rb") as stream:
            summary = make_reader(stream).get_summary()
            assert summary is not None, f"{file} is unfinished"
            total += summary.statistics.message_count
    return total


@pytest.mark.parametrize(
    ("sig", "ignored_before"),
    [(signal.SIGTERM, False), (signal.SIGINT, True)],
    ids=["sigterm", "sigint-in-a-script's-background"],
)
def test_a_signal_ends_up_record_within_2_s_with_a_finished_bag(tmp_path, sig, ignored_before):
    """SIGTERM, or SIGINT to a background job of a script (which inherits SIGINT ignored), ends
    `tmaze up --record` at once with status 130, its bag finished (summary and footer)."""
    bag = tmp_path / "bag"

    def start_as_a_script_would() -> None:
        if ignored_before:
            signal.signal(signal.SIGINT, signal.SIG_IGN)

    up = subprocess.Popen(
        [sys.executable, "-m", "tmaze_cli.main", "up", "--record", str(bag)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=start_as_a_script_would,
    )
    try:
        deadline = time.monotonic() + scaled(120)
        while not _recording(bag) and up.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert _recording(bag), up.stderr.read() if up.poll() is not None else "not recording"
        up.send_signal(sig)
        signalled = time.monotonic()
        rc = up.wait(timeout=scaled(60))
        took = time.monotonic() - signalled
    finally:
        up.kill()
        up.wait()
    stderr = up.stderr.read()
    assert rc == 130, stderr
    assert took < 2.0, f"{took:.2f} s after {sig.name}"
    assert f"{sig.name}: the graph is closed" in stderr
    assert _finished(bag) > 0


def test_up_refuses_to_start_beside_a_node_of_its_own(tmp_path, ros_context):
    """A second controller on the domain answered the simulator's readings too, and changed
    `tmaze up`'s results without a word."""
    import rclpy

    other = rclpy.create_node("tmaze_controller", context=ros_context)
    try:
        done = _up("--lockstep", "--episodes", "1", "--steps", "20")
    finally:
        other.destroy_node()
    assert done.returncode == 2, done.stderr
    line = done.stderr.strip().splitlines()[-1]
    assert line.startswith("tmaze up: error: /tmaze_controller "), line
    assert " on ROS_DOMAIN_ID=" in line


@pytest.mark.parametrize("role", ["sim", "controller"])
def test_a_node_warns_when_another_of_its_name_joins(ros_context, role):
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from tmaze_ros.nodes.controller_node import ControllerNode
    from tmaze_ros.nodes.sim_node import SimNode

    genome = [Parameter("genome_file", value=str(default_genome_path()))]
    node = (
        SimNode(context=ros_context)
        if role == "sim"
        else ControllerNode(context=ros_context, parameter_overrides=genome)
    )
    warnings: list[str] = []

    class Logger:  # the node's logger, as the watcher calls it
        def warning(self, text: str) -> None:
            warnings.append(text)

        def __getattr__(self, name: str):
            return lambda *a, **k: None

    node.node.get_logger = Logger  # type: ignore[method-assign]
    elsewhere = Context()  # another participant, as another process would be
    rclpy.init(context=elsewhere)
    name = node.node.get_name()
    twin = rclpy.create_node(name, context=elsewhere)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node.node)
    try:
        deadline = time.monotonic() + scaled(60)
        while not any("other node(s) named" in w for w in warnings):
            assert time.monotonic() < deadline, warnings
            executor.spin_once(timeout_sec=0.1)
    finally:
        executor.shutdown()
        twin.destroy_node()
        elsewhere.try_shutdown()
        node.node.destroy_node()
    (warning,) = [w for w in warnings if "other node(s) named" in w]
    assert f"1 other node(s) named /{name} on ROS_DOMAIN_ID=" in warning
