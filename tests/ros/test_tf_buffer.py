"""The node's own TF buffer (o2o_afford_ros/tf_buffer.py): tf2's rules on hand-built trees.

Expected values are written from the geometry, not from the buffer: a chain's transform is
the product of its edges; between two samples the translation moves linearly and the
rotation by slerp (a yaw from 0 to 90 degrees is 45 degrees half way).
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from o2o_afford_ros.geometry import invert, transform_from_xyz_rpy
from o2o_afford_ros.tf_buffer import TransformBuffer, TransformError
from o2o_core.geometry.rotations import matrix_to_quat_xyzw

S = 1_000_000_000  # ns per second


def _set(buf, parent, child, stamp_ns, xyzrpy, static=False):
    t = transform_from_xyz_rpy(xyzrpy)
    buf.set_transform(parent, child, stamp_ns, t[:3, 3], matrix_to_quat_xyzw(t[:3, :3]), static=static)
    return t


def test_chain_through_the_common_parent():
    buf = TransformBuffer()
    base_head = _set(buf, "base_link", "head", 5 * S, [0.1, 0.0, 1.2, 0.0, 0.3, 0.2], static=True)
    head_cam = _set(buf, "head", "camera_optical", 5 * S, [0.05, 0.0, 0.1, -np.pi / 2, 0.0, -np.pi / 2],
                    static=True)
    base_grip = _set(buf, "/base_link", "gripper", 5 * S, [0.4, -0.2, 0.9, 0.1, 0.0, 1.0])
    # camera -> gripper goes up to base_link and down again
    expected = invert(base_grip) @ base_head @ head_cam
    np.testing.assert_allclose(buf.lookup("gripper", "camera_optical", 5 * S), expected, atol=1e-12)
    np.testing.assert_allclose(buf.lookup("camera_optical", "gripper", 5 * S), invert(expected), atol=1e-12)
    np.testing.assert_allclose(buf.lookup("base_link", "base_link", 0), np.eye(4))
    assert buf.frames() == ["base_link", "camera_optical", "gripper", "head"]


def test_interpolation_between_samples_and_latest():
    buf = TransformBuffer()
    _set(buf, "odom", "base_link", 10 * S, [0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    _set(buf, "odom", "base_link", 12 * S, [2.0, 0.0, 0.0, 0.0, 0.0, np.pi / 2])
    half = buf.lookup("odom", "base_link", 11 * S)
    np.testing.assert_allclose(half, transform_from_xyz_rpy([1.0, 0.0, 0.0, 0.0, 0.0, np.pi / 4]), atol=1e-12)
    quarter = buf.lookup("odom", "base_link", 10 * S + S // 2)
    np.testing.assert_allclose(quarter, transform_from_xyz_rpy([0.5, 0, 0, 0, 0, np.pi / 8]), atol=1e-12)
    # 0 = latest available: the last sample
    np.testing.assert_allclose(buf.lookup("odom", "base_link", 0)[:3, 3], [2.0, 0.0, 0.0], atol=1e-12)


def test_extrapolation_unknown_and_disconnected_frames_are_errors():
    buf = TransformBuffer()
    _set(buf, "odom", "base_link", 10 * S, [0, 0, 0, 0, 0, 0])
    _set(buf, "odom", "base_link", 11 * S, [1, 0, 0, 0, 0, 0])
    _set(buf, "map", "other", 10 * S, [0, 0, 0, 0, 0, 0], static=True)
    for stamp, where in ((9 * S, "past"), (12 * S, "future")):
        with pytest.raises(TransformError, match=where) as err:
            buf.lookup("odom", "base_link", stamp)
        assert err.value.kind == "extrapolation"
    with pytest.raises(TransformError) as err:
        buf.lookup("odom", "camera", 10 * S)
    assert err.value.kind == "unknown_frame" and "'camera'" in str(err.value)
    with pytest.raises(TransformError) as err:
        buf.lookup("odom", "other", 10 * S)
    assert err.value.kind == "disconnected"
    # a single sample answers only its own time, a static one every time
    single = TransformBuffer()
    _set(single, "a", "b", 10 * S, [1, 0, 0, 0, 0, 0])
    single.lookup("a", "b", 10 * S)
    with pytest.raises(TransformError):
        single.lookup("a", "b", 10 * S + 1)
    np.testing.assert_allclose(buf.lookup("map", "other", 12345 * S), np.eye(4))


def test_history_is_bounded_and_bad_transforms_are_refused():
    buf = TransformBuffer(cache_s=1.0)
    for i in range(100):
        _set(buf, "odom", "base_link", i * S // 10, [i, 0, 0, 0, 0, 0])
    with pytest.raises(TransformError, match="past"):
        buf.lookup("odom", "base_link", 8 * S)           # dropped: more than 1 s behind the newest
    np.testing.assert_allclose(buf.lookup("odom", "base_link", 9 * S)[:3, 3], [90, 0, 0])
    with pytest.raises(ValueError):
        buf.set_transform("a", "a", 0, [0, 0, 0], [0, 0, 0, 1])
    with pytest.raises(ValueError):
        buf.set_transform("a", "b", 0, [0, 0, np.nan], [0, 0, 0, 1])
    with pytest.raises(ValueError):
        buf.set_transform("a", "b", 0, [0, 0, 0], [0, 0, 0, 0])


def test_a_jump_back_in_time_starts_the_history_anew():
    """A bag replayed in a loop: its clock restarts 30 s back; the new samples must be kept."""
    buf = TransformBuffer(cache_s=10.0)
    for i in range(31):
        _set(buf, "odom", "base_link", 100 * S + i * S, [i, 0, 0, 0, 0, 0])
    for i in range(3):
        _set(buf, "odom", "base_link", 100 * S + i * S, [i, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(buf.lookup("odom", "base_link", 101 * S + S // 2)[:3, 3], [1.5, 0, 0])
    with pytest.raises(TransformError, match="future"):
        buf.lookup("odom", "base_link", 125 * S)        # the previous loop's samples are gone


def test_wait_for_returns_once_the_transform_arrives_and_times_out_otherwise():
    buf = TransformBuffer()
    _set(buf, "odom", "base_link", 10 * S, [0, 0, 0, 0, 0, 0])

    def later():
        time.sleep(0.1)
        _set(buf, "odom", "base_link", 12 * S, [2, 0, 0, 0, 0, 0])

    thread = threading.Thread(target=later)
    thread.start()
    np.testing.assert_allclose(buf.wait_for("odom", "base_link", 11 * S, 5.0)[:3, 3], [1, 0, 0])
    thread.join()
    start = time.monotonic()
    with pytest.raises(TransformError, match="future"):
        buf.wait_for("odom", "base_link", 20 * S, 0.2)
    assert time.monotonic() - start >= 0.2


def test_the_tf2_ros_backend_converts_transforms_and_errors():
    """Tf2RosTransforms on a stand-in of tf2_ros (not installed here): what it hands tf2_ros and
    what it makes of the answers and of each tf2 exception."""
    from types import SimpleNamespace

    pytest.importorskip("rclpy")
    from o2o_afford_ros.tf_listener import Tf2RosTransforms

    class TransformException(Exception):
        pass

    class LookupException(TransformException):
        pass

    class ExtrapolationException(TransformException):
        pass

    t = transform_from_xyz_rpy([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    q = matrix_to_quat_xyzw(t[:3, :3])
    calls = []

    class Buffer:
        def __init__(self, cache_time):
            self.cache_s = cache_time.nanoseconds / 1e9

        def lookup_transform(self, target, source, time, timeout):
            calls.append((target, source, time.nanoseconds, timeout.nanoseconds))
            if source == "missing":
                raise LookupException("frame missing does not exist")
            if source == "old":
                raise ExtrapolationException("extrapolation into the past")
            return SimpleNamespace(transform=SimpleNamespace(
                translation=SimpleNamespace(x=t[0, 3], y=t[1, 3], z=t[2, 3]),
                rotation=SimpleNamespace(x=q[0], y=q[1], z=q[2], w=q[3])))

    fake = SimpleNamespace(Buffer=Buffer, TransformListener=lambda buffer, node: SimpleNamespace(),
                           LookupException=LookupException, ExtrapolationException=ExtrapolationException,
                           ConnectivityException=type("ConnectivityException", (TransformException,), {}))
    tf = Tf2RosTransforms(node=None, cache_s=7.0, tf2_ros=fake)
    assert tf.buffer.cache_s == 7.0
    np.testing.assert_allclose(tf.lookup("base_link", "camera", 5 * S + 3, 0.25), t, atol=1e-12)
    assert calls[-1] == ("base_link", "camera", 5 * S + 3, 250_000_000)
    for source, kind in (("missing", "unknown_frame"), ("old", "extrapolation")):
        with pytest.raises(TransformError) as err:
            tf.lookup("base_link", source, 0, 0.1)
        assert err.value.kind == kind and source in str(err.value)
