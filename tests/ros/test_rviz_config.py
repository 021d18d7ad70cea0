"""rviz/affordance.rviz: a valid RViz 2 config that shows what the node publishes.

RViz is not installed here, so the file is read as the YAML it is and every display that
subscribes to a topic is checked against the node: the topic is one node.py publishes
(and docs/node.md's table lists), of the message type the display reads, with a QoS the
node's reliable, volatile publishers can serve; the affordance cloud is coloured by the
field the node writes, over its [0, 1] range.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
RVIZ_FILE = ROOT / "rviz" / "affordance.rviz"
PACKAGE = "o2o_afford_ros"
#: The message type each RViz display class subscribes to.
DISPLAY_TYPES = {"rviz_default_plugins/PointCloud2": "PointCloud2",
                 "rviz_default_plugins/PoseArray": "PoseArray",
                 "rviz_default_plugins/MarkerArray": "MarkerArray"}


def node_publishers() -> dict[str, str]:
    """{topic: message type} of every ``create_publisher(Type, "topic", ...)`` in node.py."""
    tree = ast.parse((ROOT / "o2o_afford_ros" / "node.py").read_text())
    return {call.args[1].value: call.args[0].id for call in ast.walk(tree)
            if isinstance(call, ast.Call) and isinstance(call.func, ast.Attribute)
            and call.func.attr == "create_publisher" and len(call.args) > 1
            and isinstance(call.args[0], ast.Name) and isinstance(call.args[1], ast.Constant)}


def documented_publishers() -> set[str]:
    """Topic names of the ``| pub |`` rows of docs/node.md's topic table."""
    text = (ROOT / "docs" / "node.md").read_text()
    return set(re.findall(r"^\| pub \| `([^`]+)` \|", text, flags=re.MULTILINE))


def displays(config: dict) -> list[dict]:
    """Every display of the config, groups opened."""
    found, todo = [], list(config["Visualization Manager"]["Displays"])
    while todo:
        display = todo.pop(0)
        found.append(display)
        todo += display.get("Displays", [])
    return found


def topic_displays(config: dict) -> list[dict]:
    return [d for d in displays(config) if isinstance(d.get("Topic"), dict)]


@pytest.fixture(scope="module")
def config() -> dict:
    return yaml.safe_load(RVIZ_FILE.read_text())


def check_topics(config: dict) -> list[str]:
    """Problems of the config's topic displays against the node's publishers (none = [])."""
    published, documented = node_publishers(), documented_publishers()
    problems = []
    for display in topic_displays(config):
        topic, cls = display["Topic"]["Value"], display["Class"]
        if topic not in published:
            problems.append(f"{display['Name']}: the node publishes no {topic!r}")
        elif DISPLAY_TYPES.get(cls) != published[topic]:
            problems.append(f"{display['Name']}: {cls} cannot show {published[topic]} {topic!r}")
        if topic not in documented:
            problems.append(f"{display['Name']}: {topic!r} is not in docs/node.md's table")
        qos = display["Topic"]
        if qos.get("Durability Policy", "Volatile") != "Volatile":
            problems.append(f"{display['Name']}: the node's publishers are volatile")
    return problems


def test_every_topic_is_one_the_node_publishes(config):
    assert {"affordance_cloud", "best_poses", "markers"} <= set(node_publishers())
    assert check_topics(config) == []
    shown = {d["Topic"]["Value"] for d in topic_displays(config) if d["Enabled"]}
    assert {"affordance_cloud", "best_poses", "markers"} <= shown


@pytest.mark.parametrize("change, problem", [
    (("Affordance", "affordance_clouds"), "publishes no 'affordance_clouds'"),
    (("Best poses", "/best_poses"), "publishes no '/best_poses'"),
    (("Suggestions", "affordance_cloud"), "cannot show PointCloud2"),
])
def test_a_wrong_topic_is_caught(config, change, problem):
    import copy

    broken = copy.deepcopy(config)
    name, topic = change
    [display] = [d for d in displays(broken) if d.get("Name") == name]
    display["Topic"]["Value"] = topic
    assert any(problem in p for p in check_topics(broken)), check_topics(broken)


@pytest.mark.ros
def test_the_cloud_is_coloured_by_the_field_the_node_writes(config):
    from std_msgs.msg import Header

    from o2o_afford_ros.messages import affordance_cloud

    [cloud] = [d for d in topic_displays(config) if d["Topic"]["Value"] == "affordance_cloud"]
    msg = affordance_cloud(Header(frame_id="base_link"), np.zeros((3, 3), np.float32),
                           np.array([0.0, 0.5, 1.0], np.float32))
    assert cloud["Color Transformer"] == "Intensity"
    assert cloud["Channel Name"] in [f.name for f in msg.fields if f.name not in "xyz"]
    assert cloud["Autocompute Intensity Bounds"] is False
    assert (cloud["Min Intensity"], cloud["Max Intensity"]) == (0, 1)  # affordance in [0, 1]
    # RViz's rainbow runs red (min) .. violet (max); inverted, high affordance is red
    assert cloud["Use rainbow"] is True and cloud["Invert Rainbow"] is True


def test_the_view_has_a_fixed_frame(config):
    assert config["Visualization Manager"]["Global Options"]["Fixed Frame"]


def test_setup_installs_the_config():
    from ament_index_python.packages import get_package_share_directory

    installed = Path(get_package_share_directory(PACKAGE), "rviz", RVIZ_FILE.name)
    assert installed.read_text() == RVIZ_FILE.read_text()
