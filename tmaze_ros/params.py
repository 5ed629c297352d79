"""Parameter descriptors as `ros2 param describe` shows them: a description on every parameter,
the range where one exists, read-only where a change after start-up would be ignored; and the
task parameters the simulator, controller and evolver nodes share."""

from __future__ import annotations

from typing import TYPE_CHECKING

from tmaze_sim.task_config import KNOBS, TASK_PRESETS, TaskConfig, task_preset, task_with_settings

from .interfaces import ros

if TYPE_CHECKING:
    from rcl_interfaces.msg import ParameterDescriptor
    from rclpy.node import Node


def descriptor(
    description: str,
    *,
    read_only: bool = False,
    integers: tuple[int, int] | None = None,
    floats: tuple[float, float] | None = None,
) -> ParameterDescriptor:
    """A new rcl_interfaces ParameterDescriptor (rclpy writes the parameter's name and type into
    the one it is given, so none may be shared); rclpy refuses a value outside the range, at
    start-up too."""
    r = ros()
    d = r.ParameterDescriptor(description=description, read_only=read_only)
    if integers is not None:
        d.integer_range = [r.IntegerRange(from_value=integers[0], to_value=integers[1], step=1)]
    if floats is not None:
        d.floating_point_range = [
            r.FloatingPointRange(from_value=floats[0], to_value=floats[1], step=0.0)
        ]
    return d


def declare_task(node: Node, *, read_only: bool) -> None:
    """Declare `task`, a task preset (TASK_PRESETS; default paper), and `task_set`, KNOB=VALUE
    strings applied on top of it as `--set` applies them (default none); `task_of` reads them."""
    node.declare_parameter(
        "task",
        "paper",
        descriptor(
            f"the task's free choices: one of {', '.join(TASK_PRESETS)}", read_only=read_only
        ),
    )
    text = f"KNOB=VALUE overrides of the task's knobs ({', '.join(KNOBS)})"
    declare_string_array(node, "task_set", text, read_only=read_only)


def declare_string_array(node: Node, name: str, text: str, *, read_only: bool = False) -> None:
    """Declare a string-array parameter whose default is the empty list."""
    string_array = ros().Parameter.Type.STRING_ARRAY
    if node.declare_parameter(name, string_array, descriptor(text)).value is None:
        # a value, though empty (an empty list has no type of its own): rclpy's GetParameters
        # answers nothing for a request that names a parameter without one
        node.set_parameters([ros().Parameter(name, string_array, [])])
    if read_only:  # only now, with its value: a read-only parameter takes no value afterwards
        fixed = descriptor(text, read_only=True)
        fixed.type = string_array.value
        node.set_descriptor(name, fixed)


def task_of(node: Node) -> TaskConfig:
    """The task the node's `task` and `task_set` parameters make; a UserError (a ValueError)
    saying which is wrong."""
    preset = task_preset(str(node.get_parameter("task").value), "parameter task")
    return task_with_settings(preset, list(node.get_parameter("task_set").value), "task_set")
