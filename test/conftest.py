"""Test isolation: every test session gets its own ROS_DOMAIN_ID and loopback-only DDS (the
tmaze default, tmaze_contract.env: every socket on 127.0.0.1).

Set at import time, before any test imports rclpy, and inherited by every subprocess a test starts.
The domain is held with a lock file for the whole session, so test sessions running side by side
on one machine never share a domain.

Every wait of the suite is a deadline on a condition scaled by one factor for a busy machine,
TMAZE_TEST_TIMEOUT_SCALE (default 4): test/timeouts.py (`scaled`, `wait_until`).
"""

import fcntl
import os
import random
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, TYPE_CHECKING

import pytest

from tmaze_contract.env import apply_defaults

if TYPE_CHECKING:
    from rclpy.context import Context

# Domain IDs 1..100 stay clear of 0 (the default) and of the port ranges above 101 on Linux.
DOMAIN_IDS = range(1, 101)


def claim_domain_id() -> tuple[int, IO[bytes]]:
    """A domain ID no other test session on this machine holds, and the open lock that holds
    it (released when this process ends)."""
    ids = list(DOMAIN_IDS)
    random.SystemRandom().shuffle(ids)
    for domain in ids:
        lock = (Path(tempfile.gettempdir()) / f"tmaze-ros-domain-{domain}.lock").open("ab")
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            lock.close()
            continue
        return domain, lock
    raise RuntimeError(f"every ROS domain in {DOMAIN_IDS} is held by another test session")


DOMAIN_ID, _DOMAIN_LOCK = claim_domain_id()
os.environ["ROS_DOMAIN_ID"] = str(DOMAIN_ID)
for name in (
    "ROS_STATIC_PEERS",
    "ROS_LOCALHOST_ONLY",
    "ROS_DISCOVERY_SERVER",
    "ROS_AUTOMATIC_DISCOVERY_RANGE",
    "FASTRTPS_DEFAULT_PROFILES_FILE",
):
    os.environ.pop(name, None)
apply_defaults()
os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture
def ros_context() -> Iterator["Context"]:
    """A private rclpy context, initialised for one test and shut down after it."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        context.try_shutdown()


# Test tiers (CONTRIBUTING.md, "Tests"): `pytest -m "not slow"` is the quick tier, plain `pytest`
# (CI) runs both. Slow: building with colcon, a ROS graph (every test that takes `ros_context`,
# marked here), node or CLI processes, Ray, or a whole pipeline end to end; a module of such
# tests says so itself (`pytestmark = pytest.mark.slow  # why`), a single slow test elsewhere
# carries @pytest.mark.slow.


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Mark every test that takes a ROS graph (`ros_context`) as slow."""
    for item in items:
        if "ros_context" in item.fixturenames:
            item.add_marker(pytest.mark.slow)
