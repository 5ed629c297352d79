"""The ROS back-end against the fast evaluator, and the evolver node's start/stop/progress."""

import csv
import json
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from timeouts import scaled  # noqa: E402

from tmaze_controller.genome import file_sha256  # noqa: E402
from tmaze_evolver.checkpoint import has_checkpoint, load_checkpoint  # noqa: E402
from tmaze_evolver.config import evolution_config  # noqa: E402
from tmaze_evolver.fast import FastEvaluator  # noqa: E402
from tmaze_evolver.ga import initial_population  # noqa: E402
from tmaze_evolver.run import TIMING_COLUMNS, run_config  # noqa: E402
from tmaze_evolver.run_directory import CSV_NAME  # noqa: E402
from tmaze_ros.nodes.controller_node import ControllerNode  # noqa: E402
from tmaze_ros.nodes.evolver_node import EvolverNode  # noqa: E402
from tmaze_ros.nodes.sim_node import SimNode  # noqa: E402
from tmaze_ros.ros_backend import RosBackendError, RosEvaluator  # noqa: E402
from tmaze_ros.ros_bench import measure_ros_lockstep_rtf  # noqa: E402
from tmaze_sim.task_config import TASK_PRESETS  # noqa: E402


@pytest.fixture
def graph(ros_context):
    """SimNode and ControllerNode in lockstep, spun on their own executor thread."""
    sim = SimNode(context=ros_context, parameter_overrides=[Parameter("autostart", value=False)])
    ctl = ControllerNode(context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(sim.node)
    executor.add_node(ctl.node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    yield sim
    executor.shutdown()
    thread.join(timeout=scaled(5))
    sim.node.destroy_node()
    ctl.destroy()


def test_ros_backend_equals_the_fast_evaluator(ros_context, graph):
    """The ROS back-end against the fast one: two random genomes, one trial seed, the same
    fitness and steps."""
    genomes = initial_population(2, 7150, np.random.default_rng(5), scale=0.5)
    seeds, steps = np.array([7]), 150
    fast_evaluator = FastEvaluator(nthread=1)
    fast = fast_evaluator.evaluate(genomes, seeds, steps)
    fast_final_pose = fast_evaluator.simulator(2, steps).readings.pose[1]
    with RosEvaluator(ros_context, service_timeout_s=scaled(5.0)) as evaluator:
        ros = evaluator.evaluate(genomes, seeds, steps)
    assert np.array_equal(ros.fitness, fast.fitness)
    assert np.array_equal(ros.steps, fast.steps)
    for name in ("rewards", "repeats", "reward_visits", "routes_completed"):
        assert np.array_equal(getattr(ros, name), getattr(fast, name)), name
    assert ros.reward_sequences == fast.reward_sequences
    # The sim node's last episode (genome 1) ended where the fast evaluator's did, to the bit.
    assert np.array_equal(graph.readings.pose[0], fast_final_pose)


def test_ros_backend_names_a_missing_node_and_how_to_start_it(ros_context):
    missing = r"no node /tmaze_sim.*ros2 run tmaze sim_node"
    with (
        RosEvaluator(ros_context, service_timeout_s=0.5) as evaluator,
        pytest.raises(RosBackendError, match=missing),
    ):
        evaluator.connect()


class Client:
    """The evolver node and a test node calling its services and reading ~/progress."""

    def __init__(self, context, **parameters):
        overrides = [Parameter(k, value=v) for k, v in parameters.items()]
        self.evolver = EvolverNode(context=context, parameter_overrides=overrides)
        self.node = rclpy.create_node("evolver_test", context=context)
        self.progress: list[dict] = []
        self.node.create_subscription(
            String,
            "/tmaze_evolver/progress",
            lambda m: self.progress.append(json.loads(m.data)),
            100,
        )
        self.clients = {
            name: self.node.create_client(Trigger, f"/tmaze_evolver/{name}")
            for name in ("start", "stop")
        }
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.evolver.node)
        self.executor.add_node(self.node)

    def ready(self):
        """Wait until the services answer and ~/progress reaches the test node."""
        assert self.spin_until(lambda: all(c.service_is_ready() for c in self.clients.values()))
        assert self.spin_until(lambda: self.node.count_publishers("/tmaze_evolver/progress"))

    def call(self, name):
        future = self.clients[name].call_async(Trigger.Request())
        self.executor.spin_until_future_complete(future, timeout_sec=scaled(5.0))
        return future.result()

    def spin_until(self, predicate, timeout=60.0):
        deadline = time.monotonic() + scaled(timeout)
        while time.monotonic() < deadline and not predicate():
            self.executor.spin_once(timeout_sec=0.05)
        return predicate()

    def events(self, name):
        return [p for p in self.progress if p["event"] == name]

    def close(self):
        self.evolver.destroy()
        self.executor.shutdown()
        self.node.destroy_node()


SMALL = {"population": 4, "trials": 2, "max_steps": 50, "seed": 3}
TINY = {"preset": "smoke", **SMALL}


def test_start_runs_an_evolution_and_publishes_progress(ros_context, tmp_path):
    client = Client(ros_context, **TINY, generations=2, out_dir=str(tmp_path), backend="fast")
    try:
        client.ready()
        answer = client.call("start")
        assert answer.success, answer.message
        assert client.spin_until(lambda: client.events("finished"))
        generations = client.events("generation")
        assert [g["generation"] for g in generations] == [0, 1]
        keys = {"run", "generation", "best", "mean", "best_so_far", "mean_steps", "elapsed"}
        assert keys <= set(generations[0])
        assert generations[1]["best_so_far"] >= generations[0]["best"]
        with open(tmp_path / "run_0" / CSV_NAME) as f:
            rows = list(csv.DictReader(f))
        assert [int(r["generation"]) for r in rows] == [0, 1]
        assert float(rows[1]["best_so_far"]) == generations[1]["best_so_far"]
        assert client.events("finished")[0]["runs"][0]["completed"]
    finally:
        client.close()


def test_the_task_parameters_reach_the_runs_config(ros_context, tmp_path):
    client = Client(
        ros_context,
        **TINY,
        generations=1,
        out_dir=str(tmp_path),
        task="memory",
        task_set=["repeat_penalty=1.0"],
    )
    try:
        client.ready()
        assert client.call("start").success
        assert client.spin_until(lambda: client.events("finished"))
        config = json.loads((tmp_path / "run_0" / "config.json").read_text())
        assert config["task"] == replace(TASK_PRESETS["memory"], repeat_penalty=1.0).to_dict()
        client.evolver.node.set_parameters([Parameter("task_set", value=["repeat_penalty=x"])])
        answer = client.call("start")
        assert not answer.success and "task_set repeat_penalty=x" in answer.message
    finally:
        client.close()


def test_init_from_breeds_the_first_population_from_a_genome(ros_context, tmp_path):
    agent = Path(__file__).resolve().parents[1] / "config" / "agents" / "trained" / "run_0"
    client = Client(ros_context, **TINY, generations=1, out_dir=str(tmp_path), init_from=str(agent))
    try:
        client.ready()
        assert client.call("start").success
        assert client.spin_until(lambda: client.events("finished"))
        config = json.loads((tmp_path / "run_0" / "config.json").read_text())
        assert config["init_from"] == str(agent / "agent_genome.json")
        assert config["init_sha256"] == file_sha256(agent / "agent_genome.json")
        client.evolver.node.set_parameters([Parameter("init_from", value=str(tmp_path / "no"))])
        answer = client.call("start")
        assert not answer.success and "parameter init_from" in answer.message
    finally:
        client.close()


def test_ros_backend_run_writes_what_the_fast_backend_writes(ros_context, graph, tmp_path):
    """One evolution through the ROS graph, one in-process: the same generations.csv."""
    rows = {}
    for backend in ("ros", "fast"):
        out = tmp_path / backend
        client = Client(
            ros_context,
            **{**TINY, "trials": 1, "max_steps": 40},
            generations=2,
            out_dir=str(out),
            backend=backend,
        )
        try:
            client.ready()
            assert client.call("start").success
            assert client.spin_until(lambda c=client: c.events("finished") or c.events("failed"))
            assert client.events("finished"), client.progress
        finally:
            client.close()
        with open(out / "run_0" / CSV_NAME) as f:
            rows[backend] = [
                {k: r[k] for k in r if k not in TIMING_COLUMNS} for r in csv.DictReader(f)
            ]
    assert rows["ros"] == rows["fast"] and len(rows["ros"]) == 2


def test_stop_ends_at_a_checkpoint_and_start_resumes(ros_context, tmp_path):
    client = Client(ros_context, **TINY, generations=10_000, out_dir=str(tmp_path))
    run_dir = tmp_path / "run_0"
    try:
        client.ready()
        assert client.call("start").success
        assert client.spin_until(lambda: client.events("generation"))
        again = client.call("start")
        assert not again.success and "already running" in again.message
        assert client.call("stop").success
        assert client.spin_until(lambda: client.events("stopped"))
        assert not client.call("stop").success  # nothing left to stop
        done = client.events("stopped")[0]["runs"][0]["generations_done"]
        assert 1 <= done < 10_000
        config = evolution_config("smoke", {**SMALL, "generations": 10_000})
        assert has_checkpoint(run_dir)
        assert (
            load_checkpoint(run_dir, run_config(config, 0)).state["strategy"]["generation"] == done
        )
        with open(run_dir / CSV_NAME) as f:
            assert len(list(csv.DictReader(f))) == done

        refused = client.call("start")  # the run directory exists: only a resume may use it
        assert client.spin_until(lambda: client.events("failed"))
        assert refused.success and "resume" in client.events("failed")[0]["error"]
        client.evolver.node.set_parameters([Parameter("resume", value=True)])
        client.progress.clear()
        assert client.call("start").success
        assert client.spin_until(lambda: client.events("generation"))
        assert client.events("generation")[0]["generation"] == done  # continued, not restarted
        assert client.call("stop").success
        assert client.spin_until(lambda: client.events("stopped"))
    finally:
        client.close()


def test_start_refuses_a_bad_configuration(ros_context, tmp_path):
    client = Client(ros_context, backend="gpu", out_dir=str(tmp_path))
    try:
        client.ready()
        answer = client.call("start")
        assert not answer.success and "backend" in answer.message
        client.evolver.node.set_parameters(
            [Parameter("backend", value="fast"), Parameter("out_dir", value="")]
        )
        answer = client.call("start")
        assert not answer.success and "out_dir" in answer.message
    finally:
        client.close()


@pytest.mark.slow
def test_ros_lockstep_rtf_runs_the_nodes_as_separate_processes():
    """The `tmaze bench` probe: sim and controller as child processes, one timed episode."""
    # the children's first answers wait for their imports and construction: at a load of 5-6
    # on 2 cores that took more than 30 s
    result = measure_ros_lockstep_rtf(steps=20, startup_timeout_s=scaled(30.0))
    assert result["steps"] == 20
    assert result["wall_s"] > 0 and result["setup_s"] >= 0
    assert result["rtf"] == pytest.approx(20 * 0.064 / result["wall_s"])
