"""Parameters as `ros2 param` shows them (issue 14): every parameter of every node described
under its own name and type, with a description, and read-only where a change would be ignored.
Asked over the nodes' parameter services, as `ros2 param describe` asks."""

from __future__ import annotations

import time

import pytest

rclpy = pytest.importorskip("rclpy")
from rcl_interfaces.msg import Parameter as ParameterMsg  # noqa: E402
from rcl_interfaces.msg import ParameterType  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402

from tmaze_analysis.recorder_node import RecorderNode  # noqa: E402
from tmaze_controller.node import ControllerNode  # noqa: E402
from tmaze_evolver.config import OVERRIDES  # noqa: E402
from tmaze_evolver.node import EvolverNode  # noqa: E402
from tmaze_sim.node import SimNode  # noqa: E402

RCLPY_OWN = {"use_sim_time", "start_type_description_service"}  # declared by rclpy, undescribed
# Declared by type, without a value until one is set.
UNSET = {"genome": ParameterType.PARAMETER_DOUBLE_ARRAY} | dict.fromkeys(
    [o.name for o in OVERRIDES], ParameterType.PARAMETER_INTEGER
)
READ_ONLY = {
    "tmaze_sim": {"lockstep", "real_time_factor", "autostart", "marker_bins"},
    "tmaze_controller": {"lockstep", "command_interface"},
    "tmaze_evolver": {"autostart"},
    "tmaze_recorder": None,  # every one: the bag is opened at start-up
}


def answer(executor, future, timeout=10.0):
    deadline = time.monotonic() + timeout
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
            assert client.wait_for_services(timeout_sec=10.0), name
            names = answer(ex, client.list_parameters()).result.names
            # a parameter declared by type alone has no value to get (rclpy answers nothing)
            valued = [p for p in names if p not in UNSET]
            values = dict(
                zip(valued, answer(ex, client.get_parameters(valued)).values, strict=True)
            )
            descriptors = answer(ex, client.describe_parameters(names)).descriptors
            assert len(descriptors) == len(names) > 3, name
            for parameter, d in zip(names, descriptors, strict=True):
                where = f"{name}.{parameter}"
                assert d.name == parameter, where
                want = UNSET[parameter] if parameter in UNSET else values[parameter].type
                assert d.type == want != ParameterType.PARAMETER_NOT_SET, where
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
