"""Parameter descriptors as `ros2 param describe` shows them: a description on every parameter,
the range where one exists, read-only where a change after start-up would be ignored."""

from __future__ import annotations

from typing import TYPE_CHECKING

from .interfaces import ros

if TYPE_CHECKING:
    from rcl_interfaces.msg import ParameterDescriptor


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
