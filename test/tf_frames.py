"""The frames of a bag as an RViz-style consumer looks them up: every frame id a message names
must lead, through the bag's /tf and /tf_static, to one root (odom)."""

from __future__ import annotations

from pathlib import Path

from rosbags.rosbag2 import Reader

from tmaze_contract.cdr import typestore


def bag_frames(bag: Path) -> tuple[dict[str, str], set[str]]:
    """(child -> parent of every transform in the bag, every non-empty frame id its other
    messages name); wheel speeds and activities (JointState) have no place in space."""
    ts = typestore()
    parents: dict[str, str] = {}
    named: set[str] = set()
    with Reader(bag) as reader:
        for connection, _, raw in reader.messages():
            msg = ts.deserialize_cdr(raw, connection.msgtype)
            if connection.topic.endswith(("/tf", "/tf_static")):
                parents |= {t.child_frame_id: t.header.frame_id for t in msg.transforms}
            elif connection.msgtype == "sensor_msgs/msg/JointState":
                continue
            elif hasattr(msg, "header"):
                named.add(msg.header.frame_id)
                named |= {msg.child_frame_id} if hasattr(msg, "child_frame_id") else set()
            elif hasattr(msg, "markers"):
                named |= {m.header.frame_id for m in msg.markers}
    return parents, named - {""}


def root(parents: dict[str, str], frame: str) -> str:
    """The frame at the top of ``frame``'s chain of parents."""
    for _ in range(len(parents) + 1):
        if frame not in parents:
            return frame
        frame = parents[frame]
    raise AssertionError(f"a cycle in the tf tree at {frame}")


def unreachable(bag: Path, root_frame: str = "odom") -> dict[str, str]:
    """The frames a message of the bag names that do not lead to ``root_frame``, with the root
    they lead to instead (empty: every frame is found)."""
    parents, named = bag_frames(bag)
    return {f: r for f in named if (r := root(parents, f)) != root_frame}
