"""The o2o_afford_msgs interface package: schema, and messages crossing between processes.

Cross-process tests start small rclpy peers (tests/helpers/msg_peer.py) as subprocesses with
loopback-only discovery (conftest.py sets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) and
topic/service names unique to this run, so parallel test runs cannot talk to each other.
"""

from __future__ import annotations

import importlib.util
import json
import os
import select
import subprocess
import sys
import uuid
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[2]
PEER = Path(__file__).resolve().parents[1] / "helpers" / "msg_peer.py"
PROFILE = ROOT / "config" / "fastdds_profile.xml"
PEER_TIMEOUT_S = 45


def _load_peer_module():
    spec = importlib.util.spec_from_file_location("msg_peer", PEER)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


peer = _load_peer_module()


def _unique(name: str) -> str:
    return f"o2o_test_{name}_{os.getpid()}_{uuid.uuid4().hex[:8]}"


def _env(**extra) -> dict:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    env.update(extra)
    return env


def _start(*args, env=None) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, str(PEER), *map(str, args)], env=env or _env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_ready(proc: subprocess.Popen, timeout_s: float = 30.0) -> None:
    """Block until the peer printed 'ready' (its endpoint exists), at most ``timeout_s``."""
    readable, _, _ = select.select([proc.stdout], [], [], timeout_s)
    if not readable:
        proc.kill()
        raise AssertionError(f"peer {proc.args[2:]} printed nothing within {timeout_s} s")
    line = proc.stdout.readline()
    if line.strip() != "ready":
        _, err = proc.communicate(timeout=PEER_TIMEOUT_S)
        raise AssertionError(f"peer did not start: {line!r} {err}")


def _finish(*procs: subprocess.Popen) -> None:
    """Wait for every peer (bounded), kill any left, and fail with the stderr of a bad one."""
    problems = []
    for proc in procs:
        try:
            _, err = proc.communicate(timeout=PEER_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            _, err = proc.communicate()
            problems.append(f"{proc.args[2:]} timed out: {err}")
            continue
        if proc.returncode != 0:
            problems.append(f"{proc.args[2:]} exited {proc.returncode}: {err}")
    assert not problems, "\n".join(problems)


def _kill(*procs: subprocess.Popen) -> None:
    for proc in procs:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def test_messages_and_service_have_the_agreed_fields():
    from o2o_afford_msgs.msg import AffordanceResult, PoseSuggestion
    from o2o_afford_msgs.srv import PredictAffordance

    assert AffordanceResult.get_fields_and_field_types() == {
        "header": "std_msgs/Header", "task": "string",
        "affordance_cloud": "sensor_msgs/PointCloud2",
        "suggestions": "sequence<o2o_afford_msgs/PoseSuggestion>",
        "inference_ms": "float", "model_id": "string"}
    assert PoseSuggestion.get_fields_and_field_types() == {
        "pose": "geometry_msgs/Pose", "approach": "geometry_msgs/Vector3",
        "contact_point": "geometry_msgs/Point", "score": "float", "point_index": "uint32"}
    assert PredictAffordance.Request.get_fields_and_field_types() == {
        "scene": "sensor_msgs/PointCloud2", "acting_object": "sensor_msgs/PointCloud2",
        "task": "string", "top_k": "uint32"}
    assert PredictAffordance.Response.get_fields_and_field_types() == {
        "success": "boolean", "message": "string",
        "result": "o2o_afford_msgs/AffordanceResult"}


def test_interface_definitions_are_installed_in_the_ament_index():
    from ament_index_python.packages import get_package_share_directory

    share = Path(get_package_share_directory("o2o_afford_msgs"))
    for name in ("msg/AffordanceResult.msg", "msg/PoseSuggestion.msg",
                 "srv/PredictAffordance.srv"):
        assert (share / name).read_text() == (ROOT / "msg_schemas" / name).read_text(), (
            f"installed {name} differs from msg_schemas/{name}: rerun `make setup`")


def test_affordance_result_crosses_processes_intact(tmp_path):
    from rclpy.serialization import deserialize_message

    from o2o_afford_msgs.msg import AffordanceResult

    topic, out, seed = _unique("result"), tmp_path / "received.cdr", 7
    listener = _start("listen-result", topic, out)
    publisher = None
    try:
        _wait_ready(listener)
        publisher = _start("publish-result", topic, seed, 10_000, 5)
        _finish(listener, publisher)
    finally:
        _kill(*(p for p in (listener, publisher) if p is not None))

    received = deserialize_message(out.read_bytes(), AffordanceResult)
    expected = peer.build_result(seed, 10_000, 5)
    assert received.affordance_cloud.width == 10_000 and len(received.suggestions) == 5
    np.testing.assert_array_equal(peer.cloud_to_values(received.affordance_cloud),
                                  peer.cloud_values(seed, 10_000))
    assert [s.point_index for s in received.suggestions] == \
        [s.point_index for s in expected.suggestions]
    assert received == expected  # every field, header stamp to model_id


def test_predict_service_call_crosses_processes(tmp_path):
    import rclpy

    from o2o_afford_msgs.srv import PredictAffordance

    service = _unique("predict")
    server = _start("serve", service)
    context = rclpy.Context()
    try:
        _wait_ready(server)
        rclpy.init(context=context)
        node = rclpy.create_node("test_msgs_client", context=context)
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(node)
        client = node.create_client(PredictAffordance, service)
        assert client.wait_for_service(timeout_sec=20), "service never appeared"
        request = PredictAffordance.Request(
            scene=peer.make_cloud(peer.cloud_values(1, 2_000), frame_id="base_link"),
            acting_object=peer.make_cloud(peer.cloud_values(2, 500), frame_id="base_link"),
            task="fitting", top_k=3)
        # a reply sent before the server's reply writer matched this client is dropped: the
        # request is sent again every 5 s until one copy is answered
        futures = []
        for _ in range(4):
            futures.append(client.call_async(request))
            executor.spin_until_future_complete(futures[-1], timeout_sec=5)
            if any(f.done() for f in futures):
                break
        assert any(f.done() for f in futures), "no response within 20 s"
        response = next(f for f in futures if f.done()).result()
        node.destroy_node()
        _finish(server)
    finally:
        _kill(server)
        rclpy.try_shutdown(context=context)

    assert response.success and response.message == "top_k=3"
    assert response.result.task == "fitting"
    assert response.result.header.frame_id == "base_link"
    assert response.result.affordance_cloud == request.scene
    first = peer.cloud_values(2, 500)[0]
    contact = response.result.suggestions[0].contact_point
    assert (contact.x, contact.y, contact.z) == tuple(float(v) for v in first[:3])
    assert response.result.suggestions[0].point_index == 3


def test_fastdds_profile_carries_large_best_effort_clouds(tmp_path):
    """With config/fastdds_profile.xml (32 MiB SHM segment) best-effort 4.8 MB clouds
    (300k points) arrive: 10 of 10 here, against 2 of 10 with Fast DDS's default 512 KiB
    segment (measured Dec 2026; docs/architecture.md)."""
    assert PROFILE.is_file(), f"{PROFILE} is missing"
    env = _env(FASTRTPS_DEFAULT_PROFILES_FILE=str(PROFILE))
    topic, out, sent = _unique("clouds"), tmp_path / "clouds.json", 10
    listener = _start("listen-clouds", topic, sent, out, env=env)
    publisher = None
    try:
        _wait_ready(listener)
        publisher = _start("publish-clouds", topic, 300_000, sent, env=env)
        _finish(publisher, listener)
    finally:
        _kill(*(p for p in (listener, publisher) if p is not None))
    stats = json.loads(out.read_text())
    assert stats["corrupt"] == 0
    assert stats["intact"] >= 7, (
        f"only {stats['intact']} of {sent} best-effort 4.8 MB clouds arrived: "
        "is the shared-memory segment of the Fast DDS profile in effect?")
