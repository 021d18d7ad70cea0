"""A recorded bag replayed through a running node: ``o2o replay`` in its own process, the node
(use_sim_time:=true) in another, both in a random ROS_DOMAIN_ID and namespace on loopback.

The bag (tests/helpers/bag_fixtures.py) holds four scene clouds and an acting-object cloud in a
tilted camera's frame, /tf and /tf_static (base_link -> camera), at a past epoch.  The node
(gravity_frame:=base_link: it needs the bag's /tf_static) must answer exactly the bag's clouds
(answer stamps = the recorded header stamps, answer points = the recorded points), follow the
replay's /clock (its answer-age diagnostics are seconds, not years), and give what
``o2o replay --offline`` computes for the same clouds with the camera's pose as the fixed
``input_to_gravity``.  The node's weights: a seeded, untrained checkpoint.
"""

from __future__ import annotations

import json
import os
import random
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.ros
rclpy = pytest.importorskip("rclpy")
pytest.importorskip("o2o_afford_msgs.msg")
pytest.importorskip("rosgraph_msgs.msg")
pytest.importorskip("tf2_msgs.msg")
pytest.importorskip("rosbags")

from helpers import bag_fixtures as bf
from helpers.node_process import node_env, running_node, seeded_checkpoint

from o2o_afford_ros import pointcloud2 as pc2
from o2o_afford_ros.tools import replay_offline

ROOT = Path(__file__).resolve().parents[2]
DOMAIN = random.Random(os.getpid() * 7 + 3).randint(101, 200)
NAMESPACE = f"/t_replay_{os.getpid()}"


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    return bf.record(tmp_path_factory.mktemp("bag") / "robot_run", frame="camera")


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    return seeded_checkpoint(tmp_path_factory.mktemp("weights"), "placement")


@pytest.fixture(scope="module")
def node(weights, tmp_path_factory):
    """The node on the bag's clock (a RunningNode, with its client)."""
    log_path = tmp_path_factory.mktemp("node") / "node.log"
    # reliable scene subscription: a cloud the node does not answer is the replay's fault,
    # not best effort's; the node's /diagnostics run on the bag's clock, so "up" is its
    # service and topics (the client's default readiness)
    with running_node(NAMESPACE, DOMAIN, log_path, f"weights:={weights}", "device:=cpu", "use_sim_time:=true",
                      "scene_reliability:=reliable", "warn_throttle_s:=0.0", "gravity_frame:=base_link",
                      client_name="replay_test_client") as run:
        yield run


@pytest.fixture(scope="module")
def client(node):
    return node.client


def _ns(stamp) -> int:
    return int(stamp.sec) * 10**9 + int(stamp.nanosec)


def test_bag_replayed_through_the_node(client, node, recorded, weights, tmp_path):
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from tf2_msgs.msg import TFMessage

    clocks, tf = [], []
    client.node.create_subscription(Clock, "/clock", lambda m: clocks.append(_ns(m.clock)),
                                    QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    client.node.create_subscription(TFMessage, "/tf", tf.append,
                                    QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    # one round trip of the client's own first: the node's outputs reach this client
    rng = np.random.default_rng(5)
    client.publish_object(rng.uniform(-0.05, 0.05, (100, 3)).astype(np.float32))
    assert client.request(bf.table_scene(rng, 300), timeout=90.0, resend_s=5.0) is not None, \
        node.log_path.read_text()[-3000:]

    cmd = [sys.executable, "-m", "o2o_core.cli", "replay", str(recorded.path),
           "--remap", f"/scene_cloud:={NAMESPACE}/scene_cloud",
           "--remap", f"/object_cloud:={NAMESPACE}/object_cloud", "--wait-subscribers", "30"]
    replay_log = tmp_path / "replay.log"
    with open(replay_log, "w") as log:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=log, text=True,
                                env=node_env(DOMAIN), cwd=ROOT)
    static = []
    try:
        bag_stamps = set(recorded.scene_stamps)

        def answered():
            return {_ns(m.header.stamp) for _, m in client.received["result"]} & bag_stamps

        # /tf_static was published at the replay's start; subscribing once the first bag cloud
        # is answered, this reader still gets it: latched (transient local)
        assert client.spin_until(lambda: answered() or proc.poll() is not None, 60.0)
        client.node.create_subscription(TFMessage, "/tf_static", static.append, QoSProfile(
            depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        assert client.spin_until(lambda: proc.poll() is not None, 60.0), "the replay did not end"
        client.spin_until(lambda: answered() == bag_stamps, 30.0)
    finally:
        if proc.poll() is None:
            proc.kill()
        out, _ = proc.communicate()
    assert proc.returncode == 0, replay_log.read_text()[-2000:]
    stats = json.loads(out.strip().splitlines()[-1])
    assert stats["published"] == {"/scene_cloud": 4, "/object_cloud": 1, "/tf": recorded.n_tf,
                                  "/tf_static": 1}
    span = (recorded.scene_times[-1] - bf.EPOCH_NS) / 1e9
    assert span <= stats["wall_s"] < span + 3.0  # the recorded pace (rate 1)

    # every recorded cloud answered, with its recorded stamp and points; no other stamps
    # from the bag's epoch (a re-stamped or invented cloud would show here)
    results = {}
    for _, m in client.received["result"]:
        if _ns(m.header.stamp) < bf.EPOCH_NS + 10**12:
            results[_ns(m.header.stamp)] = m
    assert sorted(results) == recorded.scene_stamps, node.log_path.read_text()[-3000:]
    clouds = {_ns(m.header.stamp): m for _, m in client.received["affordance_cloud"]}
    for stamp, xyz in zip(recorded.scene_stamps, recorded.scenes):
        assert results[stamp].header.frame_id == "camera"
        np.testing.assert_array_equal(pc2.read_points_numpy(clouds[stamp])[:, :3], xyz)

    # /clock: bag time from the bag's start to its end, never backwards, ~100 Hz
    assert clocks and clocks == sorted(clocks)
    assert clocks[0] >= bf.EPOCH_NS and clocks[-1] == recorded.scene_times[-1]
    assert len(clocks) > 50 * span
    # /tf is volatile: its first messages can go before the replay has discovered this
    # client's reader (the replay waits for the node's cloud readers only); those that came
    # are the bag's, in order
    xs = [round(m.transforms[0].transform.translation.x * 100) for m in tf]
    assert len(xs) >= recorded.n_tf // 2 and xs == sorted(set(xs)) and xs[-1] < recorded.n_tf, xs
    assert static, "the latched /tf_static did not arrive"
    assert static[0].transforms[0].child_frame_id == "camera"
    # the node ran on that clock: the age of an answered cloud (its stamp to the answer, node
    # clock) is under a second or so; on wall time it would be years
    ages = [float(kv.value) for _, a in client.received["diagnostics"] for s in a.status
            for kv in s.values if kv.key == "input_age_ms_last" and float(kv.value) >= 0]
    assert ages and 0 <= ages[-1] < 10_000, ages

    # the offline mode computes what the node answered, cloud by cloud: TF is the ROS mode's,
    # so offline the camera's pose is given as the fixed input_to_gravity
    replay_offline.run(recorded.path, tmp_path / "offline", "placement", weights, progress=False,
                       overrides={"input_to_gravity": bf.CAMERA_XYZ_RPY})
    index, arrays = replay_offline.load(tmp_path / "offline")
    for c in index["clouds"]:
        stamp = c["stamp"]["sec"] * 10**9 + c["stamp"]["nanosec"]
        heat = pc2.read_points_numpy(clouds[stamp])[:, 3]
        # (the untrained network's heat spans ~1e-4 around 0.49: the tolerance is far below it)
        np.testing.assert_allclose(arrays[c["index"]]["heat"], heat, rtol=0, atol=1e-6)
        node_sugg = results[stamp].suggestions
        assert [s.point_index for s in node_sugg] == [s["point_index"] for s in c["suggestions"]]
        np.testing.assert_allclose([[s.pose.position.x, s.pose.position.y, s.pose.position.z]
                                    for s in node_sugg], [s["position"] for s in c["suggestions"]],
                                   atol=1e-5)
