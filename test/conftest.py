"""Test isolation: every test session gets its own ROS_DOMAIN_ID and localhost-only discovery.

Set at import time, before any test imports rclpy, and inherited by every subprocess a test starts.
"""

import os
import random

import pytest

# Domain IDs 1..100 stay clear of 0 (the default) and of the port ranges above 101 on Linux.
os.environ["ROS_DOMAIN_ID"] = str(random.SystemRandom().randint(1, 100))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_STATIC_PEERS", None)
os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture
def ros_context():
    """A private rclpy context, initialised for one test and shut down after it."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        context.try_shutdown()
