"""Transforms for the node from ``/tf`` and ``/tf_static``: ``tf2_ros`` where installed, else our own.

:func:`make_transforms` returns an object with one method,
``lookup(target, source, stamp_ns, timeout_s) -> [4, 4]`` (points of ``source`` into
``target`` at the stamp, waiting up to ``timeout_s`` for the data; ``stamp_ns == 0``: latest),
raising :class:`~o2o_afford_ros.tf_buffer.TransformError` with a message that names the frames:

- :class:`Tf2RosTransforms` on a full ROS 2 install (``import tf2_ros`` works): tf2_ros'
  ``Buffer`` and ``TransformListener`` on the node;
- :class:`TopicTransforms` otherwise (the pip-only route): subscriptions to ``/tf``
  (reliable, volatile, depth 100: tf2_ros' listener QoS) and ``/tf_static`` (reliable,
  transient local: it receives what static broadcasters latched before the node started)
  feeding a :class:`~o2o_afford_ros.tf_buffer.TransformBuffer`.  ``tf2_msgs/TFMessage``
  is built by setup from its interface definition when the real package is missing
  (msg_schemas/fallback/), so both read the same topics as any tf2 broadcaster.

The ``tf_backend`` parameter chooses (``auto``: tf2_ros when it imports).
"""

from __future__ import annotations

import numpy as np

from o2o_afford_ros.messages import stamp_ns
from o2o_afford_ros.tf_buffer import TransformBuffer, TransformError, matrix

BACKENDS = ("auto", "tf2_ros", "builtin")


def transform_stamped_matrix(msg) -> np.ndarray:
    """geometry_msgs/TransformStamped -> [4, 4] (child-frame points into the header's frame)."""
    t, q = msg.transform.translation, msg.transform.rotation
    return matrix((t.x, t.y, t.z), (q.x, q.y, q.z, q.w))


class TopicTransforms:
    """The pip-only listener: ``/tf`` and ``/tf_static`` into a :class:`TransformBuffer`."""

    def __init__(self, node, cache_s: float = 10.0):
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from tf2_msgs.msg import TFMessage

        self.buffer = TransformBuffer(cache_s)
        dynamic = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        static = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._node = node
        self.subscriptions = [
            node.create_subscription(TFMessage, "/tf", lambda m: self.add(m, False), dynamic),
            node.create_subscription(TFMessage, "/tf_static", lambda m: self.add(m, True), static)]
        self.rejected = 0

    def add(self, message, static: bool) -> None:
        """Every TransformStamped of a TFMessage into the buffer (a malformed one is counted, skipped)."""
        for t in message.transforms:
            tr, q = t.transform.translation, t.transform.rotation
            try:
                self.buffer.set_transform(t.header.frame_id, t.child_frame_id, stamp_ns(t.header.stamp),
                                          (tr.x, tr.y, tr.z), (q.x, q.y, q.z, q.w), static=static)
            except ValueError:
                self.rejected += 1

    def lookup(self, target: str, source: str, stamp_ns: int, timeout_s: float) -> np.ndarray:
        return self.buffer.wait_for(target, source, stamp_ns, timeout_s)

    def close(self) -> None:
        for sub in self.subscriptions:
            self._node.destroy_subscription(sub)
        self.subscriptions = []


class Tf2RosTransforms:
    """tf2_ros' Buffer + TransformListener on ``node`` (a full ROS 2 install)."""

    def __init__(self, node, cache_s: float = 10.0, tf2_ros=None):
        if tf2_ros is None:
            import tf2_ros
        from rclpy.duration import Duration

        self._tf2 = tf2_ros
        self.buffer = tf2_ros.Buffer(cache_time=Duration(seconds=cache_s))
        self._listener = tf2_ros.TransformListener(self.buffer, node)

    def lookup(self, target: str, source: str, stamp_ns: int, timeout_s: float) -> np.ndarray:
        from rclpy.duration import Duration
        from rclpy.time import Time

        try:
            msg = self.buffer.lookup_transform(target, source, Time(nanoseconds=int(stamp_ns)),
                                               timeout=Duration(seconds=float(timeout_s)))
        except Exception as exc:  # tf2_ros.TransformException and its kinds
            kinds = (("LookupException", "unknown_frame"), ("ConnectivityException", "disconnected"),
                     ("ExtrapolationException", "extrapolation"))
            kind = next((k for name, k in kinds if isinstance(exc, getattr(self._tf2, name, ()))),
                        "unknown_frame")
            raise TransformError(kind, f"tf2_ros: {source} -> {target}: {exc}") from None
        return transform_stamped_matrix(msg)

    def close(self) -> None:
        unregister = getattr(self._listener, "unregister", None)
        if unregister is not None:
            unregister()


def tf2_ros_available() -> bool:
    try:
        import tf2_ros  # noqa: F401
    except ImportError:
        return False
    return True


def make_transforms(node, backend: str = "auto", cache_s: float = 10.0):
    """The lookup object for ``backend`` (``auto`` | ``tf2_ros`` | ``builtin``); see the module docstring."""
    if backend not in BACKENDS:
        raise ValueError(f"tf_backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if backend == "tf2_ros" or (backend == "auto" and tf2_ros_available()):
        return Tf2RosTransforms(node, cache_s)
    return TopicTransforms(node, cache_s)
