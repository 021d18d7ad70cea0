"""The managed node ``affordance_lifecycle_node``, driven from this process through the
standard lifecycle services (``~/change_state``, ``~/get_state``) of a node process.

One node process walks through every transition in order (the tests share it; each step
depends on the previous one): a configure that fails on a bad ``weights`` path, a good
configure, activate (topics and the predict service appear and answer), deactivate (they
go away, the model stays), activate again, cleanup (the model is freed) and shutdown.
Weights: a seeded, untrained checkpoint written here (plumbing, not prediction quality).
"""

from __future__ import annotations

import os
import random
import signal
import subprocess

import numpy as np
import pytest

pytestmark = pytest.mark.ros
rclpy = pytest.importorskip("rclpy")
pytest.importorskip("lifecycle_msgs.srv")
pytest.importorskip("o2o_afford_msgs.msg")

from helpers.node_process import running_node, seeded_checkpoint

DOMAIN = random.Random(os.getpid() + 7).randint(101, 200)
NAMESPACE = f"/t_life_{os.getpid()}"
BAD_WEIGHTS = "/nonexistent/weights-for-the-lifecycle-test.safetensors"


def _executable() -> str:
    """The installed executable, found the way ``ros2 run`` finds it (ament index)."""
    from ament_index_python.packages import get_package_prefix

    return os.path.join(get_package_prefix("o2o_afford_ros"), "lib", "o2o_afford_ros",
                        "affordance_lifecycle_node")


def _scene(rng, n=1500):
    xyz = np.c_[rng.uniform(-0.4, 0.4, (n, 2)), np.full((n, 1), 0.7)].astype(np.float32)
    box = rng.random(n) < 0.2
    xyz[box, 2] += rng.uniform(0, 0.15, box.sum()).astype(np.float32)
    return xyz


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    return seeded_checkpoint(tmp_path_factory.mktemp("weights"), "placement")


def _lifecycle_up(client, timeout) -> bool:
    """A managed node is up once it answers get_state (it has no topics before activate)."""
    return client.lifecycle_state(timeout=timeout) is not None


@pytest.fixture(scope="module")
def node(tmp_path_factory):
    """A lifecycle node started with a weights path that does not exist (a RunningNode, with its client)."""
    log_path = tmp_path_factory.mktemp("lifecycle") / "node.log"
    with running_node(NAMESPACE, DOMAIN, log_path, f"weights:={BAD_WEIGHTS}", "device:=cpu",
                      "max_scene_points:=1200", "diagnostics_period_s:=0.2", "warn_throttle_s:=0.0",
                      executable=_executable(), client_name="lifecycle_test_client", ready=_lifecycle_up) as run:
        yield run


@pytest.fixture(scope="module")
def client(node):
    return node.client


def _diagnostics_after(client, predicate, timeout=10.0) -> dict:
    """The first fresh /diagnostics values for which ``predicate`` holds (or the last seen)."""
    client.received["diagnostics"].clear()
    client.spin_until(lambda: bool(client.diagnostics_values()) and predicate(client.diagnostics_values()),
                      timeout)
    return client.diagnostics_values()


def _running(client) -> bool:
    """The node's topics and predict service are up (seen from this process's graph)."""
    return client.node.count_publishers(f"{NAMESPACE}/result") > 0 and client.predict_client.service_is_ready()


def _stopped(client) -> bool:
    return client.node.count_publishers(f"{NAMESPACE}/result") == 0 and \
        client.node.count_subscribers(f"{NAMESPACE}/scene_cloud") == 0 and \
        not client.predict_client.service_is_ready()


def test_1_starts_unconfigured_without_topics(client):
    assert client.lifecycle_state() == "unconfigured"
    values = _diagnostics_after(client, lambda v: v.get("state") == "unconfigured")
    assert values["state"] == "unconfigured" and values["model_id"] == ""
    assert client.spin_until(lambda: _stopped(client), 3.0)


def test_2_configure_fails_on_bad_weights_and_says_why(client, node):
    assert client.change_state("configure") is False
    assert client.lifecycle_state() == "unconfigured"
    assert client.spin_until(lambda: "configure failed" in node.log_path.read_text(), 10.0)
    log = node.log_path.read_text()
    assert BAD_WEIGHTS in log and "not found" in log
    values = _diagnostics_after(client, lambda v: v["_level"] == 2)
    assert values["_level"] == 2 and BAD_WEIGHTS in values["_message"]  # ERROR: no model: ...
    assert node.proc.poll() is None  # still running, waiting for a fix


def test_2b_configure_fails_on_an_unreadable_object_mesh(client, node, tmp_path):
    import trimesh

    mesh = tmp_path / "held.stl"
    trimesh.creation.box(extents=(0.1, 0.1, 0.1)).export(mesh)
    assert client.set_parameters({"object_mesh": str(mesh)}) == (True, "")   # readable: accepted
    mesh.unlink()                                     # gone before configure reads it again
    assert client.change_state("configure") is False
    assert client.lifecycle_state() == "unconfigured"
    assert client.spin_until(lambda: "cannot load object_mesh" in node.log_path.read_text(), 10.0)
    assert f"no such mesh file: {mesh}" in node.log_path.read_text()
    assert client.set_parameters({"object_mesh": str(mesh)})[1].startswith("cannot load object_mesh")
    assert client.set_parameters({"object_mesh": ""}) == (True, "")


def test_3_configure_loads_the_weights_but_starts_nothing(client, weights, node):
    from o2o_core.platform.cpu_features import cpu_features

    # while unconfigured a parameter change is only validated; bf16 also checks the fallback
    assert client.set_parameters({"weights": weights, "dtype": "bf16"}) == (True, "")
    assert client.change_state("configure") is True
    assert client.lifecycle_state() == "inactive"
    values = _diagnostics_after(client, lambda v: v.get("state") == "inactive" and v["model_id"])
    assert values["model_id"] and values["_level"] == 0
    assert values["score_calibration"] == "none"          # weights without a calibration sidecar
    if cpu_features().native_bf16:
        assert values["dtype"] == "bf16" and values["dtype_fallback"] == ""
    else:  # emulated bf16 would be slow: fp32, one warning in the log and the reason on /diagnostics
        assert values["dtype"] == "fp32" and "no native bf16" in values["dtype_fallback"]
        assert node.log_path.read_text().count("[dtype_fallback]") == 1
    assert client.spin_until(lambda: _stopped(client), 3.0)


def _round_trip(client, rng) -> bool:
    return client.request(_scene(rng), timeout=60.0) is not None


def test_4_activate_serves_topics_and_the_service(client):
    assert client.change_state("activate") is True
    assert client.lifecycle_state() == "active"
    assert client.wait_for_node(30.0)
    rng = np.random.default_rng(1)
    assert client.publish_object(_scene(rng, 300) * 0.2, confirm_timeout=20.0)
    assert _round_trip(client, rng)
    response = client.call_predict(client.cloud(_scene(rng)))
    assert response is not None and response.success, response and response.message
    assert _diagnostics_after(client, lambda v: v.get("state") == "active")["processed"] != "0"


def test_5_deactivate_stops_topics_and_keeps_the_model(client, node):
    model_id = client.diagnostics_values()["model_id"]
    assert client.change_state("deactivate") is True
    assert client.lifecycle_state() == "inactive"
    assert client.spin_until(lambda: _stopped(client), 10.0)
    values = _diagnostics_after(client, lambda v: v.get("state") == "inactive")
    assert values["model_id"] == model_id
    # activating again needs no reload: the topics come back and answer
    assert client.change_state("activate") is True
    assert client.wait_for_node(30.0) and _round_trip(client, np.random.default_rng(2))
    assert node.log_path.read_text().count("configured: task=") == 1


def test_6_cleanup_frees_the_model_and_shutdown_finalizes(client, node):
    assert client.change_state("deactivate") is True
    assert client.change_state("cleanup") is True
    assert client.lifecycle_state() == "unconfigured"
    values = _diagnostics_after(client, lambda v: v.get("state") == "unconfigured")
    assert values["model_id"] == "" and values["dtype"] == "" and values["score_calibration"] == ""
    assert client.change_state("activate") is False  # no such transition from unconfigured
    assert client.change_state("shutdown") is True
    assert client.lifecycle_state() == "finalized"
    node.proc.send_signal(signal.SIGINT)
    assert node.proc.wait(timeout=20) == 0, node.log_path.read_text()[-2000:]


def test_help_names_the_managed_node():
    result = subprocess.run([_executable(), "--help"], capture_output=True, text=True, timeout=60,
                            env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"))
    assert result.returncode == 0, result.stderr
    assert "usage: affordance_lifecycle_node" in result.stdout and "managed node" in result.stdout
    assert "  weights = " in result.stdout
