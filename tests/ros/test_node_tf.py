"""The node on a robot's TF tree (a node process, loopback only, the node's own TF listener).

A depth camera's optical frame sits on a tilted head that pans while the scene is seen, and
the acting object's cloud arrives in a moving gripper's frame; the test publishes /tf_static
and /tf itself, with the head's and gripper's poses sampled 50 ms before and after the
cloud's stamp, so the node must interpolate.  The same scene and object published directly in
base_link (z up) are the reference: every suggestion of the camera cloud, expressed by the
node in base_link (output_frame), must match the reference's to 1 mm and 0.1 degree.  A cloud
in an unknown frame and one older than the transforms cover are rejected with a clear reason,
and the node answers the next good cloud.  Untrained seeded weights: the frames are under
test, not the predictions.
"""

from __future__ import annotations

import os
import random

import numpy as np
import pytest

pytestmark = pytest.mark.ros
rclpy = pytest.importorskip("rclpy")
pytest.importorskip("o2o_afford_msgs.msg")
pytest.importorskip("tf2_msgs.msg")

from helpers.node_process import running_node, seeded_checkpoint

from o2o_afford_ros.geometry import apply_transform, invert, rotate, transform_from_xyz_rpy
from o2o_core.geometry.rotations import matrix_to_quat_xyzw, quat_xyzw_to_matrix

DOMAIN = random.Random(os.getpid() + 11).randint(201, 230)
NAMESPACE = f"/t_tf_{os.getpid()}"
S = 1_000_000_000
HEAD_TILT, PAN_BEFORE, PAN_AFTER = 0.6, -0.25, 0.15          # rad; the head pans while the cloud is taken
HEAD_XYZ_BEFORE, HEAD_XYZ_AFTER = np.array([0.05, 0.0, 1.3]), np.array([0.07, 0.02, 1.3])
OPTICAL = [0.08, 0.0, 0.05, -np.pi / 2, 0.0, -np.pi / 2]     # head -> camera optical (z forward, x right)


def _head(xyz, pan):
    return transform_from_xyz_rpy([*xyz, 0.0, HEAD_TILT, pan])


def _grip(ratio):
    return transform_from_xyz_rpy([0.3 + 0.1 * ratio, -0.2, 0.9, 0.4, -0.3, 0.8 + 0.4 * ratio])


def _scene(rng, n=1500):
    """A table top 0.8 m ahead of the robot with two boxes: xyz, normals [n, 3] in base_link."""
    xyz = np.c_[rng.uniform(0.5, 1.1, n), rng.uniform(-0.3, 0.3, n), np.full(n, 0.7)]
    normals = np.tile([0.0, 0.0, 1.0], (n, 1))
    box = rng.random(n) < 0.2
    xyz[box, 2] = 0.7 + rng.uniform(0, 0.15, box.sum())
    xyz[box, 0] = np.where(rng.random(box.sum()) < 0.5, 0.7, 0.9)
    normals[box] = [-1.0, 0.0, 0.0]
    return xyz.astype(np.float32), normals.astype(np.float32)


def _tf_message(entries, stamp_of):
    from geometry_msgs.msg import TransformStamped
    from tf2_msgs.msg import TFMessage

    msg = TFMessage()
    for parent, child, t, stamp_ns in entries:
        ts = TransformStamped()
        ts.header.frame_id, ts.child_frame_id = parent, child
        ts.header.stamp = stamp_of(stamp_ns)
        q = matrix_to_quat_xyzw(t[:3, :3])
        ts.transform.translation.x, ts.transform.translation.y, ts.transform.translation.z = (float(v) for v in t[:3, 3])
        ts.transform.rotation.x, ts.transform.rotation.y, ts.transform.rotation.z, ts.transform.rotation.w = (
            float(v) for v in q)
        msg.transforms.append(ts)
    return msg


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    out = tmp_path_factory.mktemp("tf")
    weights = seeded_checkpoint(out, "placement")
    log_path = out / "node.log"
    with running_node(NAMESPACE, DOMAIN, log_path, f"weights:={weights}", "device:=cpu", "warn_throttle_s:=0.0",
                      "gravity_frame:=base_link", "output_frame:=base_link", "tf_backend:=builtin",
                      "tf_timeout_s:=1.0", "top_k:=4", "suggestion_min_distance:=0.05",
                      client_name="tf_client") as run:
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from tf2_msgs.msg import TFMessage

        client, proc = run.client, run.proc
        tf_pub = client.node.create_publisher(TFMessage, "/tf", QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        static_pub = client.node.create_publisher(TFMessage, "/tf_static", QoSProfile(
            depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        yield dict(client=client, proc=proc, log=log_path, tf_pub=tf_pub, static_pub=static_pub)


def _stamp_of(client):
    from builtin_interfaces.msg import Time

    def convert(ns):
        return Time(sec=int(ns // S), nanosec=int(ns % S))
    return convert


def _answer(client, cloud, log_path, tries: int = 6):
    """Publish ``cloud`` until its result arrives (a best-effort cloud or an output sent before
    discovery finished may be lost; the same stamp is sent again) -> the AffordanceResult."""
    for _ in range(tries):
        client.publish_scene(cloud)
        got = client.wait_result(cloud.header.stamp, 10.0)
        if got is not None:
            return got["result"][1]
    raise AssertionError(log_path.read_text()[-3000:])


def _poses(result):
    out = []
    for s in result.suggestions:
        p, q = s.pose.position, s.pose.orientation
        out.append((np.array([p.x, p.y, p.z]), quat_xyzw_to_matrix([q.x, q.y, q.z, q.w]),
                    np.array([s.approach.x, s.approach.y, s.approach.z]), s.point_index))
    return out


def test_suggestions_from_a_moving_optical_frame_match_the_z_up_ones(session):
    client, log_path = session["client"], session["log"]
    stamp_of = _stamp_of(client)
    rng = np.random.default_rng(4)
    scene_base, normals_base = _scene(rng)
    obj_base = (rng.uniform(-0.04, 0.04, (300, 3)) * [1.0, 1.5, 2.0]).astype(np.float32)

    # reference: everything already in base_link
    session["static_pub"].publish(_tf_message([("base_link", "head_mount", np.eye(4), 0)], stamp_of))
    assert client.publish_object(obj_base, "base_link", confirm_timeout=30.0)
    ref_cloud = client.cloud(scene_base, "base_link", normals=normals_base)
    reference = _answer(client, ref_cloud, log_path)
    assert reference.header.frame_id == "base_link" and len(reference.suggestions) >= 2

    # the robot: camera optical frame on a panning head, object in a moving gripper
    now = client.node.get_clock().now().nanoseconds
    stamp = now - now % 1000
    before, after = stamp - 50_000_000, stamp + 50_000_000
    head_at = _head((HEAD_XYZ_BEFORE + HEAD_XYZ_AFTER) / 2, (PAN_BEFORE + PAN_AFTER) / 2)   # exact mid-point
    optical = transform_from_xyz_rpy(OPTICAL)
    base_cam = head_at @ optical
    session["static_pub"].publish(_tf_message([("head", "camera_optical", optical, 0),
                                               ("base_link", "head_mount", np.eye(4), 0)], stamp_of))
    session["tf_pub"].publish(_tf_message([
        ("base_link", "head", _head(HEAD_XYZ_BEFORE, PAN_BEFORE), before),
        ("base_link", "head", _head(HEAD_XYZ_AFTER, PAN_AFTER), after),
        ("base_link", "gripper", _grip(0.0), before), ("base_link", "gripper", _grip(1.0), after)], stamp_of))
    grip_at = _grip(0.5)
    obj_grip = apply_transform(invert(grip_at), obj_base)   # position is irrelevant, rotation is not
    assert client.publish_object(obj_grip, "gripper", confirm_timeout=30.0)
    cam_xyz = apply_transform(invert(base_cam), scene_base)
    cam_normals = rotate(invert(base_cam), normals_base)
    cloud = client.cloud(cam_xyz, "camera_optical", stamp=stamp_of(stamp), normals=cam_normals)
    result = _answer(client, cloud, log_path)
    assert result.header.frame_id == "base_link"
    assert (result.header.stamp.sec, result.header.stamp.nanosec) == (cloud.header.stamp.sec, cloud.header.stamp.nanosec)

    got, want = _poses(result), _poses(reference)
    assert len(got) == len(want)
    for (p, r, a, i), (p0, r0, a0, i0) in zip(got, want):
        assert i == i0
        assert np.linalg.norm(p - p0) < 1e-3
        angle = np.degrees(np.arccos(np.clip((np.trace(r0.T @ r) - 1) / 2, -1, 1)))
        assert angle < 0.1
        np.testing.assert_allclose(a, [0, 0, -1], atol=1e-9)          # placement approaches downwards
        np.testing.assert_allclose(a0, [0, 0, -1], atol=1e-9)
    # the affordance cloud is in base_link too: its points are the scene's
    from o2o_afford_ros.pointcloud2 import read_xyz

    xyz_out, _ = read_xyz(result.affordance_cloud)
    assert result.affordance_cloud.header.frame_id == "base_link"
    np.testing.assert_allclose(xyz_out, scene_base, atol=1e-5)


def test_unknown_frames_and_stale_clouds_are_rejected_and_the_next_cloud_is_answered(session):
    client, log_path = session["client"], session["log"]
    stamp_of = _stamp_of(client)
    scene_base, normals_base = _scene(np.random.default_rng(5))
    assert client.publish_object(scene_base[:200] * 0.05, "base_link", confirm_timeout=30.0)

    def rejected(kind, cloud):
        before = int(client.diagnostics_values().get("rejected", 0))
        client.publish_scene(cloud)
        assert client.spin_until(lambda: int(client.diagnostics_values().get("rejected", 0)) > before, 20.0), \
            log_path.read_text()[-2000:]
        values = client.diagnostics_values()
        assert values["last_error_kind"] == kind, values
        assert client.find("result", cloud.header.stamp) is None
        return values["last_error"]

    message = rejected("tf_unknown_frame", client.cloud(scene_base, "no_such_frame"))
    assert "no_such_frame" in message and "base_link" in message
    # older than every head sample the buffer holds: would need extrapolation into the past
    old_ns = client.node.get_clock().now().nanoseconds - 3600 * S
    session["tf_pub"].publish(_tf_message([("base_link", "head", _head(HEAD_XYZ_BEFORE, 0.0),
                                            client.node.get_clock().now().nanoseconds)], stamp_of))
    stale = client.cloud(scene_base, "head", stamp=stamp_of(old_ns))
    assert "extrapolation into the past" in rejected("tf_extrapolation", stale)
    good = client.cloud(scene_base, "base_link", normals=normals_base)
    assert _answer(client, good, log_path).header.frame_id == "base_link"
    assert session["proc"].poll() is None
