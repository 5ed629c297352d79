"""rclpy and the ROS interfaces (message and service types) the tmaze nodes use, in one place.

`ros()` imports them on its first call, not when this module is imported: every entry point
applies the environment defaults (tmaze_contract.env) before rclpy loads, and `--help` needs no ROS.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from types import ModuleType
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the real types, for the checker only: rclpy loads on the first ros() call
    from collections.abc import Callable

    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from rcl_interfaces.msg import (
        FloatingPointRange,
        IntegerRange,
        ParameterDescriptor,
        ParameterValue,
        SetParametersResult,
    )
    from rcl_interfaces.srv import GetParameters, SetParameters
    from rclpy.clock import Clock as RclpyClock
    from rclpy.clock import ClockType
    from rclpy.duration import Duration
    from rclpy.exceptions import ParameterException
    from rclpy.executors import Executor, SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import AllowableParameterValue, Parameter
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import CameraInfo, Image, Imu, JointState, Range
    from std_msgs.msg import String
    from std_srvs.srv import Trigger
    from tf2_msgs.msg import TFMessage
    from visualization_msgs.msg import MarkerArray


@dataclass(frozen=True)
class Ros:
    """What `ros()` gives: rclpy, its classes, and the interface types, by their own names."""

    rclpy: ModuleType
    # rclpy
    ClockType: type[ClockType]
    Duration: type[Duration]
    EventsExecutor: Callable[..., Executor]  # rclpy.experimental: a factory, not a class
    Node: type[Node]
    Parameter: type[Parameter]
    ParameterException: type[ParameterException]
    QoSProfile: type[QoSProfile]
    DurabilityPolicy: type[DurabilityPolicy]
    ReliabilityPolicy: type[ReliabilityPolicy]
    RclpyClock: type[RclpyClock]
    SignalHandlerOptions: type[SignalHandlerOptions]
    SingleThreadedExecutor: type[SingleThreadedExecutor]
    parameter_value_to_python: Callable[[ParameterValue], AllowableParameterValue]
    deserialize_message: Callable[[bytes, type], Any]  # rclpy.serialization's
    # rcl_interfaces
    FloatingPointRange: type[FloatingPointRange]
    GetParameters: type[GetParameters]
    IntegerRange: type[IntegerRange]
    ParameterDescriptor: type[ParameterDescriptor]
    SetParameters: type[SetParameters]
    SetParametersResult: type[SetParametersResult]
    # messages and services
    CameraInfo: type[CameraInfo]
    Clock: type[Clock]
    Image: type[Image]
    Imu: type[Imu]
    JointState: type[JointState]
    MarkerArray: type[MarkerArray]
    Odometry: type[Odometry]
    Range: type[Range]
    String: type[String]
    TFMessage: type[TFMessage] | None
    Trigger: type[Trigger]
    Twist: type[Twist]


@cache
def ros() -> Ros:
    """rclpy's classes and the interface types, imported once, on first use.

    ``TFMessage`` is None where tf2_msgs is not installed (it has no wheel on the package
    index; a ROS 2 install has it)."""
    import rclpy
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from rcl_interfaces.msg import (
        FloatingPointRange,
        IntegerRange,
        ParameterDescriptor,
        SetParametersResult,
    )
    from rcl_interfaces.srv import GetParameters, SetParameters
    from rclpy.clock import Clock as RclpyClock
    from rclpy.clock import ClockType
    from rclpy.duration import Duration
    from rclpy.exceptions import ParameterException
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter, parameter_value_to_python
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message
    from rclpy.signals import SignalHandlerOptions
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import CameraInfo, Image, Imu, JointState, Range
    from std_msgs.msg import String
    from std_srvs.srv import Trigger
    from visualization_msgs.msg import MarkerArray

    return Ros(
        rclpy=rclpy,
        # rclpy
        ClockType=ClockType,
        Duration=Duration,
        EventsExecutor=EventsExecutor,
        Node=Node,
        Parameter=Parameter,
        ParameterException=ParameterException,
        QoSProfile=QoSProfile,
        DurabilityPolicy=DurabilityPolicy,
        ReliabilityPolicy=ReliabilityPolicy,
        RclpyClock=RclpyClock,
        SignalHandlerOptions=SignalHandlerOptions,
        SingleThreadedExecutor=SingleThreadedExecutor,
        parameter_value_to_python=parameter_value_to_python,
        deserialize_message=deserialize_message,
        # rcl_interfaces
        FloatingPointRange=FloatingPointRange,
        GetParameters=GetParameters,
        IntegerRange=IntegerRange,
        ParameterDescriptor=ParameterDescriptor,
        SetParameters=SetParameters,
        SetParametersResult=SetParametersResult,
        # messages and services
        CameraInfo=CameraInfo,
        Clock=Clock,
        Image=Image,
        Imu=Imu,
        JointState=JointState,
        MarkerArray=MarkerArray,
        Odometry=Odometry,
        Range=Range,
        String=String,
        TFMessage=_tf_message(),
        Trigger=Trigger,
        Twist=Twist,
    )


def _tf_message() -> type[TFMessage] | None:
    try:
        from tf2_msgs import msg
    except ImportError:
        return None
    return msg.TFMessage
