"""launch/affordance.launch.py, checked without launch/launch_ros (not on PyPI).

The file is imported against tests/helpers/launch_stand_in.py (Jazzy's classes and signatures,
nothing else) and evaluated for several argument sets; what each would start is checked
against the node itself: the executables against setup.py's (and the ament index that
``ros2 run`` uses), the parameters against o2o_afford_ros/params.py's PARAMS (plus rclpy's
own ``use_sim_time``), the remapped names against the topics node.py subscribes to.  The
last tests run the resolved executable with the command line launch_ros would give it
(``--print-parameters``), so the parameter file reaches a namespaced, renamed node.
"""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from helpers import launch_stand_in as stand_in

from o2o_afford_ros.params import NODE_NAME, PARAMS, defaults

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[2]
LAUNCH_FILE = ROOT / "launch" / "affordance.launch.py"
PACKAGE = "o2o_afford_ros"
#: Parameters rclpy declares on every node itself (rclpy.node.Node).
RCLPY_PARAMETERS = {"use_sim_time"}


def setup_py_executables() -> set[str]:
    """Names setup.py installs into lib/o2o_afford_ros (what ``ros2 run`` can start)."""
    sys.path.insert(0, str(ROOT / "tools"))
    try:
        import install_ament_files
    finally:
        sys.path.pop(0)
    return {Path(f).name for dest, files in install_ament_files.read_data_files(ROOT / "setup.py")
            if dest == f"lib/{PACKAGE}" for f in files}


def node_topics(kind: str) -> set[str]:
    """Topic names node.py passes to ``create_<kind>(Type, "name", ...)`` (AST, no ROS)."""
    tree = ast.parse((ROOT / "o2o_afford_ros" / "node.py").read_text())
    return {call.args[1].value for call in ast.walk(tree)
            if isinstance(call, ast.Call) and isinstance(call.func, ast.Attribute)
            and call.func.attr == f"create_{kind}" and len(call.args) > 1
            and isinstance(call.args[1], ast.Constant) and isinstance(call.args[1].value, str)}


@pytest.fixture
def launch_module(monkeypatch):
    return stand_in.load_launch_file(LAUNCH_FILE, monkeypatch)


@pytest.fixture
def launch(launch_module, tmp_path):
    """launch(**arguments) -> what the launch file starts with those arguments."""
    description = launch_module.generate_launch_description()
    return lambda **arguments: stand_in.evaluate(description, arguments, tmp_path)


def only_node(result) -> stand_in.LaunchedNode:
    assert len(result.nodes) == 1, [n.executable for n in result.nodes]
    return result.nodes[0]


def params_file_keys(path: str) -> set[str]:
    """Parameter names of a parameter YAML, over all of its node keys."""
    data = yaml.safe_load(Path(path).read_text())
    return {name for entry in data.values() for name in entry["ros__parameters"]}


def test_default_launch_starts_affordance_node_with_the_installed_parameters(launch):
    from ament_index_python.packages import get_package_share_directory

    node = only_node(launch())
    assert (node.package, node.executable) == (PACKAGE, "affordance_node")
    assert type(node.action) is stand_in.Node
    assert (node.name, node.namespace) == (NODE_NAME, "/")
    shipped = Path(get_package_share_directory(PACKAGE), "config", "affordance_node.yaml")
    assert node.param_files[0] == str(shipped) and shipped.is_file()
    assert node.param_dicts == [{"use_sim_time": False}]
    assert node.remappings == [("scene_cloud", "scene_cloud"), ("object_cloud", "object_cloud")]
    assert ["--log-level", "info"] == node.ros_args[1:3]


def test_lifecycle_argument_starts_the_managed_node(launch):
    from lifecycle_msgs.msg import Transition

    plain = only_node(launch(lifecycle="false", autostart="true"))
    assert plain.executable == "affordance_node"
    managed = launch(lifecycle="true")
    node = only_node(managed)
    assert (node.executable, type(node.action)) == ("affordance_lifecycle_node",
                                                   stand_in.LifecycleNode)
    assert managed.events == [] and managed.handlers == []  # waits for its supervisor
    started = launch(lifecycle="true", autostart="true")
    action = only_node(started).action
    [configure] = started.events
    assert configure.transition_id == Transition.TRANSITION_CONFIGURE
    assert configure.lifecycle_node_matcher(action)
    [handler] = started.handlers
    assert handler.target_lifecycle_node is action
    assert (handler.start_state, handler.goal_state) == ("configuring", "inactive")
    [activate] = handler.entities
    assert activate.event.transition_id == Transition.TRANSITION_ACTIVATE
    assert activate.event.lifecycle_node_matcher(action)


def test_every_executable_is_one_setup_py_installs(launch):
    executables = setup_py_executables()
    for arguments in ({}, {"lifecycle": "true"}):
        node = only_node(launch(**arguments))
        assert node.package == PACKAGE
        assert node.executable in executables, (node.executable, executables)


def test_every_parameter_is_one_the_node_declares(launch, tmp_path):
    declared = {spec.name for spec in PARAMS}
    custom = tmp_path / "robot.yaml"
    custom.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"task": "fitting"}}}))
    for arguments in ({}, {"lifecycle": "true"}, {"params_file": str(custom)}):
        node = only_node(launch(**arguments))
        for values in node.param_dicts:
            assert set(values) <= declared | RCLPY_PARAMETERS, set(values) - declared
        for path in node.param_files:
            assert params_file_keys(path) <= declared | RCLPY_PARAMETERS, path
    shipped = only_node(launch()).param_files[0]
    assert params_file_keys(shipped) == declared  # the shipped file sets every parameter


def test_use_sim_time_is_an_rclpy_parameter():
    import rclpy
    from rclpy.node import Node

    context = rclpy.Context()
    rclpy.init(args=[], context=context)
    try:
        node = Node("launch_check", context=context, start_parameter_services=False)
        assert all(node.has_parameter(name) for name in RCLPY_PARAMETERS)
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_remappings_name_topics_the_node_subscribes_to(launch):
    subscribed = node_topics("subscription")
    assert {"scene_cloud", "object_cloud"} <= subscribed
    node = only_node(launch(scene_cloud="/camera/depth/points", object_cloud="/gripper/object"))
    assert node.remappings == [("scene_cloud", "/camera/depth/points"),
                               ("object_cloud", "/gripper/object")]
    assert {src for src, _ in node.remappings} <= subscribed


def test_use_sim_time_and_namespace_reach_the_command_line(launch):
    node = only_node(launch(namespace="left_arm", node_name="afford_left", use_sim_time="true"))
    assert (node.namespace, node.fqn) == ("/left_arm", "/left_arm/afford_left")
    assert node.param_dicts == [{"use_sim_time": True}]
    args = node.ros_args
    assert args[args.index("__node:=afford_left") - 1] == "-r"
    assert "__ns:=/left_arm" in args
    with pytest.raises(ValueError, match="condition"):
        launch(lifecycle="maybe")


def resolved_executable(executable: str) -> str:
    from test_ament_index import resolve_like_ros2_run

    return resolve_like_ros2_run(PACKAGE, executable)


def print_parameters(node: stand_in.LaunchedNode) -> tuple[str, dict]:
    """Run the node's executable as the launch would, with --print-parameters."""
    env = {"PATH": "/usr/bin:/bin", "HOME": os.environ.get("HOME", "/tmp"),
           "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    result = subprocess.run([resolved_executable(node.executable), "--print-parameters",
                             *node.ros_args], env=env, capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0, result.stderr
    [(name, entry)] = yaml.safe_load(result.stdout).items()
    return name, entry["ros__parameters"]


@pytest.mark.parametrize("lifecycle", ["false", "true"])
def test_a_namespaced_renamed_node_reads_the_parameter_file(launch, tmp_path, lifecycle):
    """A parameter file shaped like the shipped one (its key kept) reaches /left_arm/afford_left."""
    from ament_index_python.packages import get_package_share_directory

    shipped = Path(get_package_share_directory(PACKAGE), "config", "affordance_node.yaml")
    data = yaml.safe_load(shipped.read_text())
    [key] = data
    data[key]["ros__parameters"].update(top_k=7, task="fitting")
    robot = tmp_path / "robot.yaml"
    robot.write_text(yaml.safe_dump(data))
    node = only_node(launch(lifecycle=lifecycle, namespace="/left_arm", node_name="afford_left",
                            params_file=str(robot), use_sim_time="true"))
    name, values = print_parameters(node)
    assert name == "afford_left"
    assert (values["top_k"], values["task"]) == (7, "fitting"), f"{key!r} missed the node"


def test_the_default_launch_gives_the_declared_defaults(launch):
    _, values = print_parameters(only_node(launch()))
    assert values == defaults()


def test_setup_installs_the_launch_file_where_ros2_launch_finds_it():
    from ament_index_python.packages import get_package_share_directory

    installed = Path(get_package_share_directory(PACKAGE), "launch", LAUNCH_FILE.name)
    assert installed.read_text() == LAUNCH_FILE.read_text()
