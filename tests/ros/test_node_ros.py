"""The affordance node as a separate process, exercised through ROS 2 (loopback only).

One node process serves the whole module (start-up costs seconds).  Its weights are
checkpoints written inside the test from *seeded, untrained* models (build_model +
save_checkpoint, the checkpoint format of o2o_core/models/checkpoint.py): the tests check the node's plumbing - content, frames,
stamps, point order, service, parameters, task switch, bad inputs, drops, shutdown - not
the quality of the predictions.  A random ROS_DOMAIN_ID and namespace keep it apart from
any other ROS process on the machine.
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.ros
rclpy = pytest.importorskip("rclpy")
pytest.importorskip("o2o_afford_msgs.msg")

from helpers.node_process import running_node, seeded_checkpoint

from o2o_afford_ros import pointcloud2 as pc2

ROOT = Path(__file__).resolve().parents[2]
N_SCENE, N_OBJECT = 1500, 200
DOMAIN = random.Random(os.getpid()).randint(1, 100)
NAMESPACE = f"/t_node_{os.getpid()}"


def table_scene(rng, n=N_SCENE):
    """A table top with two boxes: xyz [n, 3] and normals [n, 3], z up (metres)."""
    top = np.c_[rng.uniform(-0.4, 0.4, (n, 2)), np.full((n, 1), 0.7)]
    normals = np.tile([0.0, 0.0, 1.0], (n, 1))
    box = rng.random(n) < 0.2
    top[box, 2] = 0.7 + rng.uniform(0, 0.15, box.sum())
    top[box, 0] = np.where(rng.random(box.sum()) < 0.5, -0.1, 0.2)
    normals[box] = [1.0, 0.0, 0.0]
    return top.astype(np.float32), normals.astype(np.float32)


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory):
    out = tmp_path_factory.mktemp("weights")
    return {task: seeded_checkpoint(out, task, seed) for seed, task in enumerate(("placement", "fitting"))}


@pytest.fixture(scope="module")
def node(checkpoints, tmp_path_factory):
    """The node under NAMESPACE in DOMAIN (a RunningNode, with its client)."""
    log_path = tmp_path_factory.mktemp("node") / "node.log"
    with running_node(NAMESPACE, DOMAIN, log_path, f"weights:={checkpoints['placement']}", "warn_throttle_s:=0.0",
                      "max_input_points:=20000", "top_k:=4", "device:=cpu", "max_scene_points:=1200",
                      client_name="test_client") as run:
        yield run


@pytest.fixture(scope="module")
def client(node):
    return node.client


def wait_log(client, log_path: Path, text: str, timeout: float = 20.0) -> bool:
    return client.spin_until(lambda: text in log_path.read_text(), timeout, step=0.05)


def test_01_scene_before_any_object_is_reported(client, node):
    xyz, _ = table_scene(np.random.default_rng(0))
    # republished until seen: the first message can go before discovery has matched the
    # node's subscription (the test's first publication; it happened on a loaded machine)
    seen = False
    for _ in range(20):
        client.publish_scene(xyz)
        if wait_log(client, node.log_path, "[no_object]", timeout=1.0):
            seen = True
            break
    assert seen, node.log_path.read_text()[-2000:]


def test_02_topic_round_trip(client):
    rng = np.random.default_rng(1)
    xyz, normals = table_scene(rng)
    assert client.publish_object(rng.uniform(-0.05, 0.05, (N_OBJECT, 3)).astype(np.float32), "base_link",
                                 confirm_timeout=30.0), "the node never counted the object cloud"
    msg = client.cloud(xyz, "table_frame", normals=normals)
    client.publish_scene(msg)
    got = client.wait_result(msg.header.stamp, 60.0,
                             topics=("result", "affordance_cloud", "best_poses", "markers"))
    assert got is not None, "no outputs for the scene"
    result = got["result"][1]
    assert result.header.frame_id == "table_frame" and result.task == "placement"
    assert result.model_id and result.inference_ms > 0
    cloud = got["affordance_cloud"][1]
    assert [f.name for f in cloud.fields] == ["x", "y", "z", "affordance"]
    assert cloud.header.frame_id == "table_frame" and cloud.width * cloud.height == N_SCENE
    out = pc2.read_points_numpy(cloud)
    np.testing.assert_array_equal(out[:, :3], xyz)   # input order, one point per input point
    assert ((out[:, 3] >= 0) & (out[:, 3] <= 1)).all()
    suggestions = result.suggestions
    assert 1 <= len(suggestions) <= 4
    assert [s.score for s in suggestions] == sorted((s.score for s in suggestions), reverse=True)
    poses = got["best_poses"][1]
    assert poses.header.frame_id == "table_frame" and len(poses.poses) == len(suggestions)
    for s, p in zip(suggestions, poses.poses):
        assert s.pose == p
        np.testing.assert_allclose([s.contact_point.x, s.contact_point.y, s.contact_point.z],
                                   xyz[s.point_index], atol=1e-5)
        assert s.pose.position.z > s.contact_point.z  # placement starts above the contact point
    markers = got["markers"][1].markers
    assert markers[0].action == markers[0].DELETEALL and len(markers) > 1
    assert all(m.header.frame_id == "table_frame" for m in markers)


def test_03_service(client):
    rng = np.random.default_rng(2)
    xyz, _ = table_scene(rng)
    obj = client.cloud(rng.uniform(-0.04, 0.04, (N_OBJECT, 3)).astype(np.float32))
    scene = client.cloud(xyz, "cam")
    response = client.call_predict(scene, obj, top_k=2)
    assert response.success and response.message == ""
    assert response.result.header.stamp == scene.header.stamp and response.result.header.frame_id == "cam"
    assert 1 <= len(response.result.suggestions) <= 2
    assert response.result.affordance_cloud.width == N_SCENE
    bad = client.call_predict(scene, obj, task="juggling")
    assert not bad.success and "unknown task" in bad.message
    empty = client.call_predict(client.cloud(xyz[:0]), obj)
    assert not empty.success and "empty" in empty.message


def test_04_parameters_and_task_switch(client, checkpoints):
    assert client.set_parameters({"top_k": 3}) == (True, "")
    assert client.get_parameters(["top_k"]) == {"top_k": 3}
    ok, reason = client.set_parameters({"top_k": 500})
    assert not ok and "top_k" in reason
    ok, reason = client.set_parameters({"task": "juggling"})
    assert not ok and "task must be one of" in reason
    ok, reason = client.set_parameters({"weights": "/nonexistent/w.safetensors"})
    assert not ok and "not found" in reason
    ok, reason = client.set_parameters({"input_to_gravity": [0.0, 0.0, 0.0]})
    assert not ok and "needs 6 numbers" in reason
    assert client.get_parameters(["task", "top_k"]) == {"task": "placement", "top_k": 3}

    xyz, _ = table_scene(np.random.default_rng(3))
    before = client.wait_result(client.publish_scene(xyz), 60.0)["result"][1]
    assert client.set_parameters({"task": "fitting", "weights": checkpoints["fitting"]}) == (True, "")
    after = client.wait_result(client.publish_scene(xyz), 60.0)["result"][1]
    assert after.task == "fitting" and after.model_id != before.model_id
    assert len(after.suggestions) <= 3
    assert client.set_parameters({"task": "placement", "weights": checkpoints["placement"]}) == (True, "")


def _raw_cloud(client, xyz, **change):
    msg = client.cloud(xyz)
    for key, value in change.items():
        setattr(msg, key, value)
    return msg


def _bad_inputs(client):
    """(name, message, log kind, processed?) for each bad input of the issue's list."""
    rng = np.random.default_rng(4)
    xyz, _ = table_scene(rng)
    holes = xyz.copy()
    holes[::7] = np.nan
    organized = client.cloud(holes)
    organized.height, organized.width = 30, 50
    organized.row_step = organized.point_step * 50
    big = client.cloud(xyz)
    big_data = np.frombuffer(bytes(big.data), "<f4").astype(">f4").tobytes()
    big.data, big.is_bigendian = big_data, True
    int_fields = client.cloud(xyz)
    for f in int_fields.fields:
        f.datatype = pc2.INT32
    no_z = client.cloud(xyz)
    no_z.fields = no_z.fields[:2]
    return [
        ("empty", client.cloud(xyz[:0]), "[empty_cloud]", False),
        ("missing z", no_z, "lacks field", False),
        ("int fields", int_fields, "must be float32", False),
        ("all NaN", client.cloud(np.full_like(xyz, np.nan)), "[all_invalid]", False),
        ("some NaN", client.cloud(holes), "[nan_points]", True),
        ("row_step", _raw_cloud(client, xyz, row_step=5), "row_step", False),
        ("data length", _raw_cloud(client, xyz, data=bytes(100)), "data length", False),
        ("big endian", big, "[big_endian]", True),
        ("organized holes", organized, "[organized_holes]", True),
        ("too large", client.cloud(np.tile(xyz, (14, 1))), "[too_large]", False),
    ]


def test_05_bad_inputs_warn_and_the_node_keeps_answering(client, node):
    good_xyz, _ = table_scene(np.random.default_rng(5))
    for name, msg, text, processed in _bad_inputs(client):
        # a new warning of this input's kind, not one an earlier input logged (a best-effort
        # cloud can be lost: it is sent again)
        seen = node.log_path.read_text().count(text)
        for _ in range(3):
            stamp = client.publish_scene(msg)
            if client.spin_until(lambda t=text, n=seen: node.log_path.read_text().count(t) > n, 10.0, step=0.05):
                break
        else:
            pytest.fail(f"{name}: no new warning containing {text!r}")
        if processed:
            got = client.wait_result(stamp, 60.0)
            assert got is not None, f"{name}: the valid rest was not processed"
            n_valid = np.isfinite(pc2.read_xyz(msg)[0]).all(1).sum()
            assert got["result"][1].affordance_cloud.width == n_valid
        good = client.wait_result(client.publish_scene(good_xyz), 60.0)
        assert good is not None, f"{name}: the node did not answer the next good cloud"
        assert node.proc.poll() is None
    assert client.call_predict(_raw_cloud(client, good_xyz, row_step=5)).message.count("row_step")


def test_06_latest_wins_counts_drops_and_diagnostics(client):
    xyz, _ = table_scene(np.random.default_rng(6))
    stamps = []
    for _ in range(15):
        stamps.append(client.publish_scene(client.cloud(xyz)))
        client.spin_until(lambda: False, 0.005)
    assert client.wait_result(stamps[-1], 60.0) is not None  # the newest always gets processed
    processed = [s for s in stamps if client.find("result", s)]
    assert len(processed) < len(stamps)
    client.spin_until(lambda: int(client.diagnostics_values().get("dropped", 0)) > 0, 5.0)
    values = client.diagnostics_values()
    # replaced-before-processing clouds are counted (DDS itself may also drop a few best-effort ones)
    assert 0 < int(values["dropped"]) and int(values["processed"]) + int(values["dropped"]) <= int(
        values["scene_received"])
    assert values["model_id"] and values["device"] == "cpu" and int(values["rejected"]) >= 7
    assert float(values["latency_ms_median"]) > 0


def test_06b_trigger_modes(client):
    xyz, _ = table_scene(np.random.default_rng(7))
    assert client.set_parameters({"trigger": "service"}) == (True, "")
    stamp = client.publish_scene(xyz)
    assert client.wait_result(stamp, 3.0) is None          # topic-driven prediction is off
    assert client.call_predict(client.cloud(xyz)).success   # the cached object_cloud is used
    assert client.set_parameters({"trigger": "topic"}) == (True, "")
    off = client.call_predict(client.cloud(xyz))
    assert not off.success and "trigger=topic" in off.message
    assert client.wait_result(client.publish_scene(xyz), 60.0) is not None
    assert client.set_parameters({"trigger": "both"}) == (True, "")


def test_06c_input_to_gravity_outputs_stay_in_the_input_frame(client):
    """A cloud whose frame has y up (rolled +90 deg about x): results come back in that frame."""
    xyz, _ = table_scene(np.random.default_rng(8))
    to_gravity = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], dtype=np.float32)  # Rx(+90 deg)
    xyz_in = xyz @ to_gravity  # = R^T p: the input frame's +y is up
    np.testing.assert_allclose(xyz_in[:, 1], xyz[:, 2])
    assert client.set_parameters({"input_to_gravity": [0.0, 0.0, 0.0, np.pi / 2, 0.0, 0.0]}) == (True, "")
    try:
        got = client.wait_result(client.publish_scene(xyz_in, "camera_frame"), 60.0)
    finally:
        assert client.set_parameters({"input_to_gravity": [0.0] * 6}) == (True, "")
    result = got["result"][1]
    np.testing.assert_array_equal(pc2.read_xyz(result.affordance_cloud)[0], xyz_in)
    for s in result.suggestions:
        contact = np.array([s.contact_point.x, s.contact_point.y, s.contact_point.z])
        np.testing.assert_allclose(contact, xyz_in[s.point_index], atol=1e-5)
        start = np.array([s.pose.position.x, s.pose.position.y, s.pose.position.z])
        assert start[1] > contact[1] and abs(start[2] - contact[2]) < 1e-4  # "above" is +y here


def test_06d_qos_mismatch_is_reported_after_a_runtime_qos_change(client, node):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import PointCloud2

    assert client.set_parameters({"scene_reliability": "reliable"}) == (True, "")
    best_effort = client.node.create_publisher(PointCloud2, "scene_cloud",
                                               QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
    try:
        assert wait_log(client, node.log_path, "[qos_mismatch]"), node.log_path.read_text()[-2000:]
        xyz, _ = table_scene(np.random.default_rng(9))
        assert client.wait_result(client.publish_scene(xyz), 60.0) is not None  # reliable pub still served
    finally:
        client.node.destroy_publisher(best_effort)
        assert client.set_parameters({"scene_reliability": "best_effort"}) == (True, "")


def test_07_ctrl_c_shuts_down_cleanly(client, node):
    proc, log_path = node.proc, node.log_path
    proc.send_signal(signal.SIGINT)
    assert proc.wait(20) == 0
    assert "Traceback" not in log_path.read_text()


def test_missing_weights_stop_the_node_with_one_clear_line():
    run = subprocess.run([sys.executable, str(ROOT / "scripts" / "affordance_node"), "--ros-args",
                          "-p", "weights:=/nonexistent/w.safetensors"], capture_output=True, text=True,
                         timeout=120, env=dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN)))
    assert run.returncode == 2
    assert "cannot load the model" in run.stderr and "not found" in run.stderr
    assert "Traceback" not in run.stderr


def test_executable_resolves_through_the_ament_index(tmp_path):
    """What `ros2 run o2o_afford_ros affordance_node` does: prefix lookup, lib/<pkg>/<exe>."""
    from ament_index_python.packages import get_package_prefix

    exe = Path(get_package_prefix("o2o_afford_ros")) / "lib" / "o2o_afford_ros" / "affordance_node"
    assert exe.is_file() and os.access(exe, os.X_OK)
    params = tmp_path / "p.yaml"
    params.write_text("affordance_node:\n  ros__parameters:\n    task: fitting\n    top_k: 9\n")
    run = subprocess.run([str(exe), "--print-parameters", "--ros-args", "--params-file", str(params),
                          "-p", "top_k:=7"], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    assert 'task: "fitting"' in run.stdout and "top_k: 7" in run.stdout
    bad = subprocess.run([str(exe), "--print-parameters", "--ros-args", "-p", "top_k:=1000"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "top_k" in bad.stderr
