"""Parameters as `ros2 param` shows them: every parameter of every node described
under its own name and type, with a description, and read-only where a change would be ignored.
Asked over the nodes' parameter services, as `ros2 param describe` asks."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from rcl_interfaces.msg import Parameter as ParameterMsg  # noqa: E402
from rcl_interfaces.msg import ParameterType  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter, parameter_value_to_python  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from timeouts import scaled  # noqa: E402

from tmaze_evolver.config import OVERRIDES  # noqa: E402
from tmaze_ros.nodes.controller_node import ControllerNode  # noqa: E402
from tmaze_ros.nodes.evolver_node import EvolverNode  # noqa: E402
from tmaze_ros.nodes.recorder_node import RecorderNode  # noqa: E402
from tmaze_ros.nodes.sim_node import SimNode  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
RCLPY_OWN = {"use_sim_time", "start_type_description_service"}  # declared by rclpy, undescribed
READ_ONLY = {
    "tmaze_sim": {
        "lockstep",
        "real_time_factor",
        "autostart",
        "marker_bins",
        "frame_prefix",
        "robot_description",
        "task",
        "task_set",
    },
    "tmaze_controller": {"lockstep", "command_interface", "task", "task_set"},
    "tmaze_evolver": {"autostart"},
    "tmaze_recorder": None,  # every one: the bag is opened at start-up
}


def answer(executor, future, timeout=10.0):
    deadline = time.monotonic() + scaled(timeout)
    while not future.done() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.02)
    assert future.done(), "no answer from the parameter service"
    return future.result()


def test_every_parameter_is_described_under_its_name_and_type(ros_context, tmp_path):
    nodes = [
        SimNode(context=ros_context, parameter_overrides=[Parameter("autostart", value=False)]),
        ControllerNode(context=ros_context),
        EvolverNode(context=ros_context),
        RecorderNode([Parameter("output", value=str(tmp_path / "bag"))], context=ros_context),
    ]
    asker = rclpy.create_node("asker", context=ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    for n in (*nodes, asker):
        ex.add_node(n if isinstance(n, rclpy.node.Node) else n.node)
    try:
        for wrapper in nodes:
            name = wrapper.node.get_name()
            client = AsyncParameterClient(asker, name)
            assert client.wait_for_services(timeout_sec=scaled(10.0)), name
            names = answer(ex, client.list_parameters()).result.names
            # rclpy answers nothing at all if one of the names has no value: each has one
            values = dict(zip(names, answer(ex, client.get_parameters(names)).values, strict=True))
            descriptors = answer(ex, client.describe_parameters(names)).descriptors
            assert len(descriptors) == len(names) > 3, name
            for parameter, d in zip(names, descriptors, strict=True):
                where = f"{name}.{parameter}"
                assert d.name == parameter, where
                assert d.type == values[parameter].type != ParameterType.PARAMETER_NOT_SET, where
                assert d.description or parameter in RCLPY_OWN, where
            read_only = {d.name for d in descriptors if d.read_only} - RCLPY_OWN
            assert read_only == (READ_ONLY[name] or set(names) - RCLPY_OWN)
            # a read-only parameter refuses a new value, with a reason
            first = sorted(read_only)[0]
            again = Parameter.from_parameter_msg(ParameterMsg(name=first, value=values[first]))
            (result,) = answer(ex, client.set_parameters([again])).results
            assert not result.successful and result.reason, f"{name}.{first}"
    finally:
        ex.shutdown()
        asker.destroy_node()
        for wrapper in reversed(nodes):
            wrapper.destroy()


def _node_process(module: str, *args: str, log) -> subprocess.Popen:
    """A node as its console script starts it (`ros2 run tmaze <node>`)."""
    return subprocess.Popen(
        [sys.executable, "-c", f"import sys; from {module} import main; sys.exit(main())", *args],
        env=os.environ,
        stdout=log,
        stderr=subprocess.STDOUT,
    )


def _dump(ex, client) -> dict:
    """Every parameter by name with its Python value, as `ros2 param dump` gathers them (one
    ListParameters, then one GetParameters for every name it listed)."""
    names = answer(ex, client.list_parameters()).result.names
    values = answer(ex, client.get_parameters(names)).values
    assert len(values) == len(names), f"GetParameters answered {len(values)} of {names}"
    return {n: parameter_value_to_python(v) for n, v in zip(names, values, strict=True)}


def test_every_parameter_is_dumped_with_the_genome_a_file_brought(ros_context, tmp_path):
    from tmaze_controller.genome import load_genome

    file = REPO / "config/example_genome.json"
    other = tmp_path / "other.npy"
    np.save(other, load_genome(file) * 0.5)
    log = (tmp_path / "nodes.log").open("w+")
    nodes = [
        _node_process("tmaze_ros.nodes.controller_node", "--genome-file", str(file), log=log),
        _node_process("tmaze_ros.nodes.evolver_node", log=log),
    ]
    asker = rclpy.create_node("asker", context=ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(asker)
    try:
        controller = AsyncParameterClient(asker, "tmaze_controller")
        assert controller.wait_for_services(timeout_sec=scaled(60.0)), Path(log.name).read_text()
        dumped = _dump(ex, controller)
        assert {"genome", "genome_file", "lockstep", "ablation"} <= set(dumped)
        assert np.array_equal(dumped["genome"], load_genome(file))
        # a file set later shows in `genome` too; one that cannot be read changes nothing
        (result,) = answer(
            ex, controller.set_parameters([Parameter("genome_file", value=str(other))])
        ).results
        assert result.successful, result.reason
        assert np.array_equal(_dump(ex, controller)["genome"], load_genome(file) * 0.5)
        bad = Parameter("genome_file", value=str(tmp_path / "missing.npy"))
        (result,) = answer(ex, controller.set_parameters([bad])).results
        assert not result.successful and "missing.npy" in result.reason
        assert np.array_equal(_dump(ex, controller)["genome"], load_genome(file) * 0.5)

        evolver = AsyncParameterClient(asker, "tmaze_evolver")
        assert evolver.wait_for_services(timeout_sec=scaled(60.0)), Path(log.name).read_text()
        dumped = _dump(ex, evolver)
        assert {o.name for o in OVERRIDES} <= set(dumped) and dumped["preset"] == "quick"
    finally:
        for process in nodes:
            process.send_signal(signal.SIGINT)
        for process in nodes:
            try:
                process.wait(timeout=scaled(30))
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        ex.shutdown()
        asker.destroy_node()
        log.close()
