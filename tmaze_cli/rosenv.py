"""Environment defaults applied by every tmaze entry point before rclpy loads.

DDS discovery stays on this machine unless the user asked otherwise, and a pip-installed
tmaze registers itself with the ament index so `ros2 run`-style lookups find it.
"""

import os
import sys
from pathlib import Path

LOCALHOST = "LOCALHOST"


def apply_defaults(environ: dict[str, str] | None = None) -> None:
    """Default discovery to LOCALHOST and put this prefix on AMENT_PREFIX_PATH."""
    env = os.environ if environ is None else environ
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", LOCALHOST)
    marker = Path(sys.prefix) / "share" / "ament_index" / "resource_index" / "packages" / "tmaze"
    prefixes = [p for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    if marker.exists() and sys.prefix not in prefixes:
        env["AMENT_PREFIX_PATH"] = os.pathsep.join([*prefixes, sys.prefix])
