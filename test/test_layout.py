"""`tmaze layout`: the Foxglove layout for any namespace, or for the robot a bag recorded, names
only topics that robot's bag has (config/foxglove_layout.json is the one for the root)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tmaze_analysis.bag import BagWriter
from tmaze_analysis.foxglove import foxglove_layout
from tmaze_cli.main import main
from tmaze_contract import scene
from tmaze_contract import topics as tp
from tmaze_contract.topics import TopicSpec

REPO = Path(__file__).resolve().parents[1]


def named_topics(layout: dict) -> set[str]:
    panels = layout["configById"]
    named = set(panels["3D!scene"]["topics"])
    named.add(panels["Image!camera"]["imageMode"]["imageTopic"])
    named.add(panels["RawMessages!events"]["topicPath"])
    for plot in ("Plot!ranges", "Plot!activity"):
        named |= {p["value"].split(".")[0] for p in panels[plot]["paths"]}
    return named


def frames(layout: dict) -> set[str]:
    scene_panel = layout["configById"]["3D!scene"]
    return {scene_panel["followTf"], scene_panel["layers"]["grid"]["frameId"]}


def test_the_shipped_layout_is_the_root_namespace_one():
    shipped = json.loads((REPO / "config/foxglove_layout.json").read_text())
    assert shipped == foxglove_layout()
    assert frames(shipped) == {"odom"}


@pytest.mark.parametrize("namespace", ["/robot1", "/fleet/epuck2/"])
def test_tmaze_layout_names_a_namespaced_robots_topics_and_frames(namespace, tmp_path, capsys):
    out = tmp_path / "layout.json"
    assert main(["layout", "--namespace", namespace, "--out", str(out)]) == 0
    assert str(out) in capsys.readouterr().out
    layout = json.loads(out.read_text())
    ns = "/" + namespace.strip("/")
    bag_topics = {ns + t for t in (*tp.TOPICS, scene.MARKERS_TOPIC)}
    assert named_topics(layout) <= bag_topics, named_topics(layout) - bag_topics
    assert frames(layout) == {ns.strip("/") + "/odom"}
    assert main(["layout", "--namespace", namespace]) == 0
    assert json.loads(capsys.readouterr().out) == layout


def test_tmaze_layout_of_a_real_robots_bag_shows_the_drivers_camera(tmp_path, capsys):
    names = ["/epuck/odom", "/epuck/image_raw", *(f"/epuck{t}" for t in tp.RANGE_TOPICS)]
    kinds = {"/epuck/odom": "nav_msgs/msg/Odometry", "/epuck/image_raw": "sensor_msgs/msg/Image"}
    specs = [TopicSpec(n, kinds.get(n, "sensor_msgs/msg/Range")) for n in names]
    BagWriter(tmp_path / "real", specs).close()
    assert main(["layout", "--bag", str(tmp_path / "real")]) == 0
    layout = json.loads(capsys.readouterr().out)
    assert layout["configById"]["Image!camera"]["imageMode"]["imageTopic"] == "/epuck/image_raw"
    assert frames(layout) == {"epuck/odom"}
    assert main(["layout", "--bag", str(tmp_path / "missing")]) == 2
