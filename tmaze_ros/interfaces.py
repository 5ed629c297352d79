"""rclpy and the ROS interfaces (message and service types) the tmaze nodes use, in one place.

`ros()` imports them on its first call, not when this module is imported: every entry point
applies the environment defaults (tmaze_ros.env) before rclpy loads, and `--help` needs no ROS.
"""

from __future__ import annotations

from functools import cache
from types import SimpleNamespace


@cache
def ros() -> SimpleNamespace:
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
    from rclpy.signals import SignalHandlerOptions
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Image, Imu, JointState, Range
    from std_msgs.msg import String
    from std_srvs.srv import Trigger
    from visualization_msgs.msg import MarkerArray

    try:
        from tf2_msgs.msg import TFMessage
    except ImportError:
        TFMessage = None

    return SimpleNamespace(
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
        # rcl_interfaces
        FloatingPointRange=FloatingPointRange,
        GetParameters=GetParameters,
        IntegerRange=IntegerRange,
        ParameterDescriptor=ParameterDescriptor,
        SetParameters=SetParameters,
        SetParametersResult=SetParametersResult,
        # messages and services
        Clock=Clock,
        Image=Image,
        Imu=Imu,
        JointState=JointState,
        MarkerArray=MarkerArray,
        Odometry=Odometry,
        Range=Range,
        String=String,
        TFMessage=TFMessage,
        Trigger=Trigger,
        Twist=Twist,
    )
