"""AffordanceClient.request resends a scene until one copy is answered (no ROS needed).

A fake transport stands in for DDS: it loses the first copies (as a best-effort
subscription or an unmatched result publisher can) and answers later ones.
"""
import time

import numpy as np

from o2o_afford_ros.demo.client import AffordanceClient


class _Executor:
    def __init__(self, transport):
        self.transport = transport

    def spin_once(self, timeout_sec):
        time.sleep(timeout_sec)
        self.transport.deliver()


class _Transport:
    """Loses the first ``lose`` scenes; answers each later one after ``delay`` s."""

    def __init__(self, lose: int, delay: float = 0.0):
        self.lose, self.delay = lose, delay
        self.sent, self.pending, self.answered = [], [], {}

    def publish(self, stamp):
        self.sent.append(stamp)
        if len(self.sent) > self.lose:
            self.pending.append((time.monotonic() + self.delay, stamp))

    def deliver(self):
        now = time.monotonic()
        for due, stamp in [p for p in self.pending if p[0] <= now]:
            self.pending.remove((due, stamp))
            self.answered[stamp] = (now, f"result-{stamp}")


def _client(transport) -> AffordanceClient:
    client = AffordanceClient.__new__(AffordanceClient)     # no rclpy: only what request uses
    client.executor = _Executor(transport)
    counter = iter(range(1, 1000))
    client.cloud = lambda xyz, frame_id="base_link", stamp=None, normals=None: next(counter)
    client.publish_scene = lambda msg: (transport.publish(msg), msg)[1]
    client.find = lambda topic, stamp: transport.answered.get(stamp)
    return client


XYZ = np.zeros((4, 3), np.float32)


def test_lost_copies_are_resent_until_one_is_answered():
    transport = _Transport(lose=2)
    got = _client(transport).request(XYZ, timeout=5.0, resend_s=0.1)
    assert got is not None and got["result"][1] == "result-3"
    assert transport.sent == [1, 2, 3]


def test_a_slow_answer_to_an_earlier_copy_still_counts():
    transport = _Transport(lose=0, delay=0.25)       # slower than one resend interval
    got = _client(transport).request(XYZ, timeout=5.0, resend_s=0.1)
    assert got["result"][1] == "result-1" and 2 <= len(transport.sent) <= 4


def test_gives_up_after_the_timeout_when_nothing_is_answered():
    transport = _Transport(lose=10 ** 6)
    start = time.monotonic()
    assert _client(transport).request(XYZ, timeout=0.5, resend_s=0.1) is None
    assert 0.5 <= time.monotonic() - start < 2.0 and 4 <= len(transport.sent) <= 7
