"""A Foxglove layout for one robot's topics: `tmaze layout [--namespace NS | --bag BAG]`.

Foxglove's panels name absolute topics, so one layout cannot serve every namespace; this makes
the layout for a namespace (the topics under it, the frames after its prefix, as sim_node's
`frame_prefix` sets them), or for a bag (its namespace and its camera topic: a real robot's bag
has the driver's `image_raw`). `config/foxglove_layout.json` is the one for the root namespace.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from tmaze_analysis.bag.reader import DRIVER_CAMERA_TOPIC
from tmaze_contract import scene
from tmaze_contract import topics as tp
from tmaze_controller.genome import N_NEURONS
from tmaze_sim.errors import UserError

N_ACTIVITY_PLOTTED = 8  # neurons in the activity plot


def _plot(title: str, paths: list[str], legend: bool) -> dict[str, Any]:
    return {
        "title": title,
        "paths": [{"value": p, "enabled": True, "timestampMethod": "headerStamp"} for p in paths],
        "showLegend": legend,
    }


def foxglove_layout(namespace: str = "", camera_topic: str = tp.CAMERA_TOPIC) -> dict[str, Any]:
    """The layout for the robot in ``namespace`` ("" or "/": the root's), its camera on
    ``camera_topic`` (a name under the namespace, such as /camera/image_raw)."""
    ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
    frame = scene.frame_prefix(ns) + tp.ODOM_FRAME
    shown: dict[str, dict[str, Any]] = {ns + scene.MARKERS_TOPIC: {"visible": True}}
    shown[ns + tp.ODOM_TOPIC] = {"visible": True, "type": "arrow"}
    shown |= {ns + t: {"visible": True} for t in tp.RANGE_TOPICS}
    panels = {
        "3D!scene": {
            "cameraState": {
                "distance": 2.2,
                "perspective": True,
                "phi": 50,
                "thetaOffset": 0,
                "targetOffset": [0.6, 0.6, 0],
                "target": [0, 0, 0],
                "targetOrientation": [0, 0, 0, 1],
                "fovy": 45,
                "near": 0.01,
                "far": 100,
            },
            "followMode": "follow-none",
            "followTf": frame,
            "scene": {"enableStats": False},
            "transforms": {"showLabel": True, "axisScale": 0.3},
            "topics": shown,
            "layers": {
                "grid": {
                    "layerId": "foxglove.Grid",
                    "visible": True,
                    "frameId": frame,
                    "size": 2,
                    "divisions": 20,
                }
            },
        },
        "Image!camera": {
            "imageMode": {"imageTopic": ns + camera_topic, "colorMode": "gradient"},
            "cameraState": {},
        },
        "Plot!ranges": _plot(
            "IR ranges (m)", [f"{ns}{t}.range" for t in tp.RANGE_TOPICS], legend=True
        ),
        "Plot!activity": _plot(
            f"network activity (first {N_ACTIVITY_PLOTTED} of {N_NEURONS} neurons)",
            [f"{ns}{tp.ACTIVITY_TOPIC}.position[{i}]" for i in range(N_ACTIVITY_PLOTTED)],
            legend=False,
        ),
        "RawMessages!events": {
            "topicPath": ns + tp.EVENTS_TOPIC,
            "diffEnabled": False,
            "expansion": "all",
        },
    }
    return {
        "configById": panels,
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1},
        "layout": {
            "direction": "row",
            "first": "3D!scene",
            "second": {
                "direction": "column",
                "first": {
                    "direction": "row",
                    "first": "Image!camera",
                    "second": "RawMessages!events",
                    "splitPercentage": 50,
                },
                "second": {
                    "direction": "column",
                    "first": "Plot!ranges",
                    "second": "Plot!activity",
                    "splitPercentage": 50,
                },
                "splitPercentage": 40,
            },
            "splitPercentage": 55,
        },
    }


def bag_layout(bag: str | os.PathLike[str]) -> dict[str, Any]:
    """The layout for a bag: its namespace (where its odometry is) and its camera topic."""
    from rosbags.rosbag2 import Reader

    try:
        with Reader(Path(bag)) as reader:
            topics = {c.topic for c in reader.connections}
    except Exception as exc:  # ReaderError, OSError, and what rosbags' parsers meet in a bad file
        raise UserError(f"{bag}: not a bag rosbags can read: {type(exc).__name__}: {exc}") from None
    odom = sorted(t for t in topics if t.endswith(tp.ODOM_TOPIC))
    if not odom:
        raise UserError(f"{bag}: no odometry topic (...{tp.ODOM_TOPIC}) to find its robot by")
    ns = odom[0].removesuffix(tp.ODOM_TOPIC)
    camera = tp.CAMERA_TOPIC
    if ns + camera not in topics and ns + DRIVER_CAMERA_TOPIC in topics:
        camera = DRIVER_CAMERA_TOPIC
    return foxglove_layout(ns, camera)
