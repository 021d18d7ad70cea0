"""Small rclpy peer processes for tests/ros/test_msgs.py (each role runs in its own process).

Roles (``python msg_peer.py ROLE ...``):

    listen-result TOPIC OUT        subscribe (reliable, transient-local), write the first
                                   AffordanceResult as CDR bytes to OUT, exit 0
    publish-result TOPIC SEED N K  publish build_result(SEED, N, K) once a subscriber has
                                   matched; exit when it has gone (it got the message)
    serve SERVICE                  answer one PredictAffordance call (see answer_request), exit
    listen-clouds TOPIC COUNT OUT  best-effort subscriber: write how many intact clouds of
                                   the expected content arrived (JSON) to OUT, exit after
                                   COUNT of them, 3 s after the last one, or at 20 s
    publish-clouds TOPIC N COUNT   best-effort: publish COUNT clouds of N points, 0.1 s apart

Every wait is bounded: a peer that does not see its partner within its deadline exits 3
with a message on stderr. Clouds: fields x, y, z, affordance (float32), metres, frame
"cambase"; content is a pure function of the seed so the test can rebuild it.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np

DEADLINE_S = 20.0
QUIET_S = 3.0
FIELDS = ("x", "y", "z", "affordance")


def cloud_values(seed: int, n_points: int) -> np.ndarray:
    """[n_points, 4] float32: x, y, z in [-1, 1] m and affordance in [0, 1]."""
    rng = np.random.default_rng(seed)
    values = rng.uniform(-1.0, 1.0, size=(n_points, 4)).astype(np.float32)
    values[:, 3] = (values[:, 3] + 1.0) / 2.0
    return values


def make_cloud(values: np.ndarray, frame_id: str = "cambase"):
    """sensor_msgs/PointCloud2 (unorganized, little-endian) from [n, 4] float32 values."""
    from sensor_msgs.msg import PointCloud2, PointField

    values = np.ascontiguousarray(values, dtype="<f4")
    msg = PointCloud2()
    msg.header.frame_id = frame_id
    msg.height, msg.width = 1, values.shape[0]
    msg.fields = [PointField(name=name, offset=4 * i, datatype=PointField.FLOAT32, count=1)
                  for i, name in enumerate(FIELDS)]
    msg.is_bigendian = False
    msg.point_step = 16
    msg.row_step = 16 * values.shape[0]
    msg.data = values.tobytes()
    msg.is_dense = True
    return msg


def cloud_to_values(msg) -> np.ndarray:
    """[n, 4] float32 view of a cloud made by make_cloud."""
    return np.frombuffer(bytes(msg.data), dtype="<f4").reshape(msg.height * msg.width, 4)


def build_result(seed: int, n_points: int, n_suggestions: int):
    """A fully populated AffordanceResult whose every field depends on ``seed``."""
    from geometry_msgs.msg import Point, Pose

    from o2o_afford_msgs.msg import AffordanceResult, PoseSuggestion

    values = cloud_values(seed, n_points)
    result = AffordanceResult()
    result.header.frame_id = "cambase"
    result.header.stamp.sec, result.header.stamp.nanosec = 1_700_000_000 + seed, 123_456_789
    result.task = "placement"
    result.affordance_cloud = make_cloud(values)
    result.affordance_cloud.header = result.header
    order = np.argsort(-values[:, 3])[:n_suggestions]
    for rank, index in enumerate(order):
        x, y, z, score = (float(v) for v in values[index])
        pose = Pose()
        pose.position.x, pose.position.y, pose.position.z = x, y, z + 0.05 * (rank + 1)
        yaw = 0.3 * rank
        pose.orientation.z, pose.orientation.w = float(np.sin(yaw / 2)), float(np.cos(yaw / 2))
        result.suggestions.append(PoseSuggestion(
            pose=pose, contact_point=Point(x=x, y=y, z=z), score=score,
            point_index=int(index)))
    result.inference_ms = 12.5 + seed
    result.model_id = f"sha256:{seed:064x}"
    return result


def answer_request(request):
    """The test server's reply: the scene echoed as affordance cloud, one suggestion at the
    object's first point, task and top_k reflected into fields the client can check."""
    from o2o_afford_msgs.msg import PoseSuggestion
    from o2o_afford_msgs.srv import PredictAffordance

    response = PredictAffordance.Response()
    response.success = True
    response.message = f"top_k={request.top_k}"
    response.result.header = request.scene.header
    response.result.task = request.task
    response.result.affordance_cloud = request.scene
    first = cloud_to_values(request.acting_object)[0]
    suggestion = PoseSuggestion(score=1.0, point_index=request.top_k)
    suggestion.contact_point.x, suggestion.contact_point.y, suggestion.contact_point.z = (
        float(v) for v in first[:3])
    response.result.suggestions = [suggestion]
    response.result.model_id = "echo"
    return response


def _qos(reliable: bool):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    if reliable:
        return QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
    return QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE)


def _spin_until(node, done, deadline_s: float = DEADLINE_S) -> bool:
    import rclpy

    end = time.monotonic() + deadline_s
    while not done():
        if time.monotonic() > end:
            return False
        rclpy.spin_once(node, timeout_sec=0.05)
    return True


def _fail(message: str) -> int:
    print(f"msg_peer: {message}", file=sys.stderr)
    return 3


def listen_result(node, topic: str, out: str) -> int:
    from rclpy.serialization import serialize_message

    from o2o_afford_msgs.msg import AffordanceResult

    got = []
    node.create_subscription(AffordanceResult, topic, got.append, _qos(True))
    print("ready", flush=True)
    if not _spin_until(node, lambda: got):
        return _fail(f"no AffordanceResult on {topic} within {DEADLINE_S} s")
    with open(out, "wb") as handle:
        handle.write(serialize_message(got[0]))
    return 0


def publish_result(node, topic: str, seed: int, n_points: int, n_suggestions: int) -> int:
    from o2o_afford_msgs.msg import AffordanceResult

    publisher = node.create_publisher(AffordanceResult, topic, _qos(True))
    if not _spin_until(node, lambda: publisher.get_subscription_count() > 0):
        return _fail(f"no subscriber matched {topic} within {DEADLINE_S} s")
    publisher.publish(build_result(seed, n_points, n_suggestions))
    # Transient-local + reliable: stay until the listener has taken it and left.
    if not _spin_until(node, lambda: publisher.get_subscription_count() == 0):
        return _fail(f"the subscriber of {topic} did not finish within {DEADLINE_S} s")
    return 0


def serve(node, service: str) -> int:
    from o2o_afford_msgs.srv import PredictAffordance

    calls = []

    def handle(request, response):
        calls.append(request)
        return answer_request(request)

    node.create_service(PredictAffordance, service, handle)
    print("ready", flush=True)
    if not _spin_until(node, lambda: calls):
        return _fail(f"no call of {service} within {DEADLINE_S} s")
    # A reply sent before this server's reply writer matched the client is dropped, and the
    # client calls again: serve until the client has left.
    if not _spin_until(node, lambda: node.count_clients(service) == 0):
        return _fail(f"the client of {service} did not leave within {DEADLINE_S} s")
    return 0


def listen_clouds(node, topic: str, count: int, out: str) -> int:
    from sensor_msgs.msg import PointCloud2

    stats = {"intact": 0, "corrupt": 0}
    last_arrival = [float("inf")]

    def on_cloud(msg):
        values = cloud_to_values(msg)
        expected = cloud_values(0, values.shape[0])
        stats["intact" if np.array_equal(values, expected) else "corrupt"] += 1
        last_arrival[0] = time.monotonic()

    node.create_subscription(PointCloud2, topic, on_cloud, _qos(False))
    print("ready", flush=True)
    # Stop after `count` clouds, or QUIET_S after the last one (the rest were dropped).
    _spin_until(node, lambda: stats["intact"] >= count
                or time.monotonic() - last_arrival[0] > QUIET_S)
    with open(out, "w") as handle:
        json.dump(stats, handle)
    return 0


def publish_clouds(node, topic: str, n_points: int, count: int) -> int:
    from sensor_msgs.msg import PointCloud2

    publisher = node.create_publisher(PointCloud2, topic, _qos(False))
    if not _spin_until(node, lambda: publisher.get_subscription_count() > 0):
        return _fail(f"no subscriber matched {topic} within {DEADLINE_S} s")
    _spin_until(node, lambda: False, deadline_s=1.0)  # the reader matches us too
    cloud = make_cloud(cloud_values(0, n_points))
    for _ in range(count):
        publisher.publish(cloud)
        _spin_until(node, lambda: False, deadline_s=0.1)
    return 0


ROLES = {
    "listen-result": (listen_result, (str, str)),
    "publish-result": (publish_result, (str, int, int, int)),
    "serve": (serve, (str,)),
    "listen-clouds": (listen_clouds, (str, int, str)),
    "publish-clouds": (publish_clouds, (str, int, int)),
}


def main(argv: list[str]) -> int:
    if not argv or argv[0] not in ROLES:
        return _fail(f"usage: msg_peer.py {{{'|'.join(ROLES)}}} ARGS...")
    role, types = ROLES[argv[0]]
    if len(argv) - 1 != len(types):
        return _fail(f"{argv[0]} takes {len(types)} arguments")
    args = [kind(value) for kind, value in zip(types, argv[1:])]

    import rclpy

    rclpy.init()
    node = rclpy.create_node(f"msg_peer_{argv[0].replace('-', '_')}")
    try:
        return role(node, *args)
    finally:
        node.destroy_node()
        rclpy.shutdown()


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
