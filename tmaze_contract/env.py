"""Environment defaults applied by every tmaze entry point before rclpy loads (entry.py).

DDS stays on this machine unless the user asked otherwise, and a pip-installed tmaze registers
itself with the ament index so `ros2 run`-style lookups find it.

Loopback only by default: unless discovery was widened, every participant takes the Fast DDS
profile ``fastdds_loopback.xml`` (FASTRTPS_DEFAULT_PROFILES_FILE; Fast DDS 2.14 as in Jazzy reads
that name), whose UDP transport is restricted to 127.0.0.1 by ``interfaceWhiteList``, with the
discovery range SYSTEM_DEFAULT so that rmw_fastrtps uses the profile as it is (its LOCALHOST
mode would add a UDP transport on every interface: discovery stayed local, but the sockets
listened on 0.0.0.0, and a peer elsewhere that named this host saw every topic). The one switch
that opens the graph to a real robot's network is ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``;
a profile file of the user's own, or ROS_DISCOVERY_SERVER, is left alone as well. A profile
file that is missing or is no XML is an error (`profile_problem`), not ignored: Fast DDS would
go on with its built-in participant, whose UDP sockets listen on every interface.
"""

import os
import sys
import xml.etree.ElementTree as ElementTree
from pathlib import Path

LOCALHOST = "LOCALHOST"
RANGE = "ROS_AUTOMATIC_DISCOVERY_RANGE"
PROFILES = "FASTRTPS_DEFAULT_PROFILES_FILE"
LOOPBACK_PROFILE = Path(__file__).with_name("fastdds_loopback.xml")
OPEN_SWITCH = f"{RANGE}=SUBNET"


def loopback_only(environ: dict[str, str] | None = None) -> bool:
    """Whether tmaze's loopback profile is in force in this environment."""
    env = os.environ if environ is None else environ
    return env.get(PROFILES) == str(LOOPBACK_PROFILE)


def profile_problem(environ: dict[str, str] | None = None) -> str | None:
    """What is wrong with the Fast DDS profile file in force, or None (none set, or it reads as
    XML): a missing or broken one makes Fast DDS fall back to its defaults, every interface."""
    env = os.environ if environ is None else environ
    name = env.get(PROFILES)
    if not name:
        return None
    try:
        root = ElementTree.parse(name).getroot()
    except OSError as exc:
        return f"{PROFILES}={name}: cannot be read ({exc.strerror or exc})"
    except ElementTree.ParseError as exc:
        return f"{PROFILES}={name}: not XML ({exc})"
    if root.tag.rsplit("}", 1)[-1] not in ("profiles", "dds"):
        return f"{PROFILES}={name}: not a Fast DDS profiles file (its root is <{root.tag}>)"
    return None


PROFILE_FIX = (
    f"point {PROFILES} at a readable Fast DDS XML profiles file, or unset it (tmaze then "
    "uses its loopback-only profile)"
)


def apply_defaults(environ: dict[str, str] | None = None) -> None:
    """Loopback-only DDS unless discovery was widened (LOCALHOST discovery where a profile of
    the user's own is in force), and this prefix on AMENT_PREFIX_PATH."""
    env = os.environ if environ is None else environ
    own_choice = env.get(PROFILES) or env.get("ROS_DISCOVERY_SERVER")
    if (env.get(RANGE) or LOCALHOST) == LOCALHOST and not own_choice:
        env[PROFILES] = str(LOOPBACK_PROFILE)
        env[RANGE] = "SYSTEM_DEFAULT"
    elif not env.get(RANGE):
        env[RANGE] = LOCALHOST
    marker = Path(sys.prefix) / "share" / "ament_index" / "resource_index" / "packages" / "tmaze"
    prefixes = [p for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    if marker.exists() and sys.prefix not in prefixes:
        env["AMENT_PREFIX_PATH"] = os.pathsep.join([*prefixes, sys.prefix])
