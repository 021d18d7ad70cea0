"""A small rclpy client of the affordance node, for the demo, the benchmark and the tests.

It owns its own rclpy context and a single-threaded executor that it spins only inside
its ``wait_*`` / ``call_*`` methods, so it can live in any process next to other ROS code.
Publishes ``scene_cloud`` (reliable: matches best-effort and reliable subscribers) and
``object_cloud`` (reliable, transient local: latched for a node that starts later);
records ``result``, ``affordance_cloud``, ``best_poses``, ``markers`` and ``/diagnostics``
with their arrival times (bounded deques).
"""

from __future__ import annotations

import time
from collections import deque

import numpy as np


def _stamp_key(stamp) -> tuple[int, int]:
    return int(stamp.sec), int(stamp.nanosec)


class AffordanceClient:
    """Talks to one affordance node under ``namespace`` (e.g. ``/demo``).

    ``domain_id``: ROS domain (default: ROS_DOMAIN_ID / 0), e.g. to isolate a test.
    """

    def __init__(self, namespace: str = "", node_name: str = "affordance_client",
                 node_under_test: str = "affordance_node", keep: int = 64,
                 domain_id: int | None = None):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import PointCloud2
        from visualization_msgs.msg import MarkerArray

        from o2o_afford_msgs.msg import AffordanceResult
        from o2o_afford_msgs.srv import PredictAffordance

        self.context = rclpy.Context()
        rclpy.init(args=[], context=self.context, domain_id=domain_id)
        self.node = Node(node_name, namespace=namespace or "/", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        reliable = QoSProfile(depth=2, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.scene_pub = self.node.create_publisher(PointCloud2, "scene_cloud", reliable)
        self.object_pub = self.node.create_publisher(PointCloud2, "object_cloud", latched)
        self.received: dict[str, deque] = {}
        for topic, cls in (("result", AffordanceResult), ("affordance_cloud", PointCloud2),
                           ("best_poses", PoseArray), ("markers", MarkerArray),
                           ("/diagnostics", DiagnosticArray)):
            box: deque = deque(maxlen=keep)
            self.received[topic.lstrip("/")] = box
            self.node.create_subscription(cls, topic, lambda m, b=box: b.append((time.perf_counter(), m)),
                                          QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        self.predict_client = self.node.create_client(PredictAffordance, "predict")
        self._srv_type = PredictAffordance
        self._target = node_under_test
        self._param_clients: dict = {}
        self._replied: set = set()  # service clients that have received an answer

    # ------------------------------------------------------------------ messages
    def header(self, frame_id: str = "base_link", stamp=None):
        from std_msgs.msg import Header

        return Header(frame_id=frame_id, stamp=stamp or self.node.get_clock().now().to_msg())

    def cloud(self, xyz: np.ndarray, frame_id: str = "base_link", stamp=None, normals=None):
        """PointCloud2 of ``xyz`` [n, 3] (+ normal_x/y/z when ``normals`` [n, 3] is given)."""
        from o2o_afford_ros.pointcloud2 import create_cloud_with_fields

        extra = {} if normals is None else {f"normal_{c}": normals[:, i] for i, c in enumerate("xyz")}
        return create_cloud_with_fields(self.header(frame_id, stamp), xyz, extra)

    def publish_object(self, xyz: np.ndarray, frame_id: str = "base_link",
                       confirm_timeout: float = 0.0) -> bool:
        """Publish the acting object's cloud.

        With ``confirm_timeout`` > 0, wait until the node's /diagnostics count it as received
        (so a scene published next cannot overtake it) -> whether that was seen in time.
        """
        before = int(self.diagnostics_values().get("object_received", 0))
        self.object_pub.publish(self.cloud(xyz, frame_id))
        if confirm_timeout <= 0:
            return True
        return self.spin_until(
            lambda: int(self.diagnostics_values().get("object_received", 0)) > before, confirm_timeout)

    def publish_scene(self, xyz_or_msg, frame_id: str = "base_link", normals=None):
        """Publish a scene cloud (array or ready message) -> its header stamp."""
        msg = xyz_or_msg if hasattr(xyz_or_msg, "fields") else self.cloud(xyz_or_msg, frame_id, normals=normals)
        self.scene_pub.publish(msg)
        return msg.header.stamp

    # ------------------------------------------------------------------ waiting
    def spin_until(self, done, timeout: float, step: float = 0.02) -> bool:
        """Spin until ``done()`` is true or ``timeout`` seconds pass -> whether it became true."""
        end = time.monotonic() + timeout
        while True:
            if done():
                return True
            if time.monotonic() > end:
                return False
            self.executor.spin_once(timeout_sec=step)

    def call(self, client, request, timeout: float, resend_s: float = 5.0, probe=None):
        """Send ``request`` to ``client``'s service until it is answered -> the response, or None
        when no answer came within ``timeout`` seconds.

        A service is "ready" to a client once the request path has matched, which can be before
        the server's reply writer has matched this client's reply reader.  A reply sent in that
        window is dropped (the server warns "failed to send response (timeout)") and its request
        never completes.  So a request that may run twice is sent again every ``resend_s``
        seconds and the first answer wins.  A request that must run once (a lifecycle
        transition, a parameter change) gives a harmless ``probe`` request instead: the probe is
        sent again until one is answered, which proves the reply path, and then the request is
        sent once.  A client that has had an answer skips the probe.
        """
        end = time.monotonic() + timeout
        if not self.spin_until(client.service_is_ready, timeout):
            return None
        if probe is not None and client not in self._replied:
            if self._answer_one_of_copies(client, probe, end, resend_s) is None:
                return None
        return self._answer_one_of_copies(client, request, end, resend_s if probe is None else timeout)

    def _answer_one_of_copies(self, client, request, end: float, resend_s: float):
        """Send ``request`` now and every ``resend_s`` s until ``end`` (monotonic) -> the first
        answer or None; the copies left unanswered are dropped from the client."""
        futures = []
        try:
            future = self.resend_until(lambda: futures.append(client.call_async(request)),
                                       lambda: next((f for f in futures if f.done()), None), end, resend_s)
        finally:
            for f in futures:
                if not f.done():
                    client.remove_pending_request(f)
        if future is None:
            return None
        self._replied.add(client)
        return future.result()

    def resend_until(self, send, answer, end: float, resend_s: float):
        """Call ``send()`` now and every ``resend_s`` seconds, spinning in between, until
        ``answer()`` is not None or ``end`` (time.monotonic) passes -> that answer, or None."""
        while True:
            send()
            left = end - time.monotonic()
            if self.spin_until(lambda: answer() is not None, min(resend_s, max(left, 0.0))):
                return answer()
            if time.monotonic() >= end:
                return None

    def wait_for_node(self, timeout: float = 60.0) -> bool:
        """Wait until the node's service and topics are matched with this client."""
        return self.spin_until(lambda: self.predict_client.service_is_ready()
                               and self.scene_pub.get_subscription_count() > 0
                               and self.object_pub.get_subscription_count() > 0
                               and self.node.count_publishers("result") > 0, timeout)

    def find(self, topic: str, stamp):
        """The received message on ``topic`` whose header stamp equals ``stamp``, or None."""
        key = _stamp_key(stamp)
        for t, msg in reversed(self.received[topic]):
            header = msg.markers[0].header if hasattr(msg, "markers") and msg.markers else \
                getattr(msg, "header", None)
            if header is not None and _stamp_key(header.stamp) == key:
                return t, msg
        return None

    def wait_result(self, stamp, timeout: float = 30.0, topics=("result",)):
        """Wait for a message with ``stamp`` on each of ``topics`` -> {topic: (time, msg)} or None."""
        if not self.spin_until(lambda: all(self.find(t, stamp) for t in topics), timeout):
            return None
        return {t: self.find(t, stamp) for t in topics}

    def request(self, scene_xyz: np.ndarray, frame_id: str = "base_link", normals=None,
                topics=("result",), timeout: float = 60.0, resend_s: float = 5.0):
        """Publish a scene until the outputs of one copy arrive -> {topic: (time, msg)} or None.

        One publish can go unanswered without anything being wrong: the default best-effort
        ``scene_cloud`` subscription may drop a cloud, and right after discovery the node's
        outputs can leave before its publishers have matched this client's subscriptions.
        So the scene is sent again, with a new stamp, every ``resend_s`` seconds; the first
        copy whose outputs arrive on all ``topics`` is returned.

        Args:
            scene_xyz: (N, 3) float scene points in ``frame_id``; normals: (N, 3) or None.
            timeout: seconds in all before giving up.
        """
        end = time.monotonic() + timeout
        stamps = []

        def answered():
            return next((s for s in stamps if all(self.find(t, s) for t in topics)), None)

        stamp = self.resend_until(
            lambda: stamps.append(self.publish_scene(self.cloud(scene_xyz, frame_id, normals=normals))),
            answered, end, resend_s)
        return None if stamp is None else {t: self.find(t, stamp) for t in topics}

    def timed_round_trips(self, scene_xyz: np.ndarray, frame_id: str, repeats: int, timeout: float,
                          normals=None):
        """One untimed warm-up, then ``repeats`` timed round trips, one at a time.

        The warm-up (it also warms the model) goes through :meth:`request`, so a first cloud
        lost to discovery or best effort is sent again, after ``timeout`` / 3 seconds: a cold
        first inference is not cut short by a copy that would still be in the node's queue
        when the timed passes start.  Each timed pass publishes once.

        Args:
            scene_xyz: (N, 3) float scene points in ``frame_id``; normals: (N, 3) or None.
            repeats: timed round trips after the warm-up.
        Returns:
            (latencies, inference, last): latencies (repeats,) ms from publish to the result's
            arrival in this process, inference (repeats,) the node's own ``inference_ms`` of each,
            and the last AffordanceResult message.
        Raises:
            RuntimeError: a result did not arrive within ``timeout`` seconds.
        """
        got = self.request(scene_xyz, frame_id, normals=normals, timeout=timeout, resend_s=timeout / 3)
        if got is None:
            raise RuntimeError(f"no result for the scene within {timeout:.0f} s")
        latencies, inference, last = [], [], got["result"][1]
        for _ in range(repeats):
            msg = self.cloud(scene_xyz, frame_id, normals=normals)
            sent = time.perf_counter()
            self.publish_scene(msg)
            got = self.wait_result(msg.header.stamp, timeout)
            if got is None:
                raise RuntimeError(f"no result for the scene within {timeout:.0f} s")
            received, last = got["result"]
            latencies.append((received - sent) * 1e3)
            inference.append(float(last.inference_ms))
        return np.asarray(latencies), np.asarray(inference), last

    def call_predict(self, scene_msg, object_msg=None, task: str = "", top_k: int = 0,
                     timeout: float = 60.0):
        """Call the ``predict`` service -> its response (None on timeout)."""
        from sensor_msgs.msg import PointCloud2

        request = self._srv_type.Request(scene=scene_msg, acting_object=object_msg or PointCloud2(),
                                         task=task, top_k=top_k)
        # a lost copy is sent again after a third of the timeout: a cold first inference on a
        # slow CPU is not cut short by copies queueing behind it
        return self.call(self.predict_client, request, timeout, resend_s=max(5.0, timeout / 3))

    # ------------------------------------------------------------------ parameters
    def _param_client(self, kind: str):
        from rcl_interfaces.srv import GetParameters, SetParametersAtomically

        if kind not in self._param_clients:
            cls = {"set": SetParametersAtomically, "get": GetParameters}[kind]
            name = {"set": "set_parameters_atomically", "get": "get_parameters"}[kind]
            self._param_clients[kind] = self.node.create_client(cls, f"{self._target}/{name}")
        return self._param_clients[kind]

    def set_parameters(self, values: dict, timeout: float = 60.0) -> tuple[bool, str]:
        """Set node parameters atomically -> (successful, reason)."""
        from rcl_interfaces.srv import SetParametersAtomically
        from rclpy.parameter import Parameter

        client = self._param_client("set")
        if not self.spin_until(client.service_is_ready, timeout):
            return False, "parameter service not available"
        request = SetParametersAtomically.Request(
            parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
        # probe: an empty change, which sets nothing
        response = self.call(client, request, timeout, probe=SetParametersAtomically.Request())
        if response is None:
            return False, "timeout"
        return bool(response.result.successful), response.result.reason

    def get_parameters(self, names: list[str], timeout: float = 10.0) -> dict:
        """Values of the node's parameters ``names`` -> {name: value}.

        Raises:
            TimeoutError: the parameter service did not answer within ``timeout`` seconds.
        """
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python

        response = self.call(self._param_client("get"), GetParameters.Request(names=names), timeout)
        if response is None:
            raise TimeoutError(f"{self._target}/get_parameters did not answer within {timeout:.0f} s")
        return {n: parameter_value_to_python(v) for n, v in zip(names, response.values)}

    # ------------------------------------------------------------------ lifecycle
    def _lifecycle_client(self, kind: str):
        from lifecycle_msgs.srv import ChangeState, GetState

        if kind not in self._param_clients:
            cls = {"change_state": ChangeState, "get_state": GetState}[kind]
            self._param_clients[kind] = self.node.create_client(cls, f"{self._target}/{kind}")
        return self._param_clients[kind]

    def change_state(self, transition: str, timeout: float = 60.0) -> bool | None:
        """Trigger a lifecycle transition of a managed node by label (``configure``,
        ``activate``, ``deactivate``, ``cleanup``, ``shutdown``; ``~/change_state``)
        -> whether it succeeded (None when the service did not answer in time)."""
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState

        # probe: a transition label no state machine has, which is refused and changes nothing
        probe = ChangeState.Request(transition=Transition(label="o2o_client_probe"))
        response = self.call(self._lifecycle_client("change_state"),
                             ChangeState.Request(transition=Transition(label=transition)), timeout,
                             probe=probe)
        return None if response is None else bool(response.success)

    def lifecycle_state(self, timeout: float = 10.0) -> str | None:
        """Label of the managed node's current state (``~/get_state``), None on timeout."""
        from lifecycle_msgs.srv import GetState

        response = self.call(self._lifecycle_client("get_state"), GetState.Request(), timeout)
        return None if response is None else str(response.current_state.label)

    def diagnostics_values(self) -> dict:
        """Key/values of the latest /diagnostics status from the node (empty when none yet)."""
        for _, array in reversed(self.received["diagnostics"]):
            for status in array.status:
                if status.name.split(":")[0].endswith(self._target):
                    return {kv.key: kv.value for kv in status.values} | {
                        "_level": int.from_bytes(status.level, "little") if isinstance(status.level, bytes)
                        else int(status.level), "_message": status.message}
        return {}

    def close(self) -> None:
        import rclpy

        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)
