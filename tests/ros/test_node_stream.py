"""The node under a stream faster than it can predict (a node process, loopback only).

Behaviour, not timing: the publisher sends clouds faster than the node answers, every 7th
one malformed, for a few seconds.  The node must stay alive, answer, answer only about
clouds that were published (never a malformed one), and once the stream stops its last
answer must be about one of the last few clouds published: a node that queued the stream
and worked through the backlog would still be answering old clouds then.  /diagnostics
must show the stream (input and answer rates, drops, rejections, the answered cloud's age).
The speed itself is measured by ``o2o bench-node`` (docs/PERFORMANCE.md).
"""

from __future__ import annotations

import os
import random
import time

import numpy as np
import pytest

pytestmark = pytest.mark.ros
rclpy = pytest.importorskip("rclpy")
pytest.importorskip("o2o_afford_msgs.msg")

from helpers.node_process import running_node, seeded_checkpoint

from o2o_afford_ros.tools.bench_node import malformed_copy

DOMAIN = random.Random(os.getpid() + 7).randint(101, 200)
NAMESPACE = f"/t_stream_{os.getpid()}"
N_SCENE = 6000
RATE_HZ, STREAM_S, MALFORMED_EVERY = 60.0, 4.0, 7


@pytest.fixture(scope="module")
def streamed(tmp_path_factory):
    """Run the stream once -> dict of what was published and answered, and the node's state."""
    out = tmp_path_factory.mktemp("stream")
    weights = seeded_checkpoint(out, "placement")
    log_path = out / "node.log"
    rng = np.random.default_rng(3)
    xyz = np.c_[rng.uniform(-0.4, 0.4, (N_SCENE, 2)), np.full((N_SCENE, 1), 0.7)].astype(np.float32)
    obj = rng.uniform(-0.05, 0.05, (300, 3)).astype(np.float32)
    with running_node(NAMESPACE, DOMAIN, log_path, f"weights:={weights}", "device:=cpu", "warn_throttle_s:=0.0",
                      f"max_scene_points:={N_SCENE}", client_name="stream_client") as run:
        client, proc = run.client, run.proc
        assert client.publish_object(obj, confirm_timeout=30.0)
        good = client.cloud(xyz)
        bad = malformed_copy(good)
        # warm-up: the first answer (model warm, outputs matched)
        assert client.request(xyz, timeout=90.0) is not None, log_path.read_text()[-2000:]
        answers = []
        sub = client.node.create_subscription(
            type(good), "affordance_cloud",
            lambda m: answers.append((time.monotonic(), (m.header.stamp.sec, m.header.stamp.nanosec))), 10)
        published, malformed = [], []
        start = next_pub = time.monotonic()
        count = 0
        while time.monotonic() - start < STREAM_S:
            if time.monotonic() >= next_pub:
                count += 1
                msg = bad if count % MALFORMED_EVERY == 0 else good
                msg.header.stamp = client.node.get_clock().now().to_msg()
                client.scene_pub.publish(msg)
                key = (msg.header.stamp.sec, msg.header.stamp.nanosec)
                (malformed if msg is bad else published).append(key)
                next_pub += 1.0 / RATE_HZ
            client.executor.spin_once(timeout_sec=max(0.0, next_pub - time.monotonic()))
        stopped = time.monotonic()
        diag_at_stop = client.diagnostics_values()
        inference_s = float(client.diagnostics_values().get("inference_ms_median", 0)) / 1e3
        # a node answering the newest cloud is done within ~2 predictions of the stream's end
        client.spin_until(lambda: False, max(3.0, 6 * inference_s))
        diag = client.diagnostics_values()
        client.node.destroy_subscription(sub)
        yield dict(published=published, malformed=malformed, answers=answers, stopped=stopped,
                   alive=proc.poll() is None, diag=diag, diag_at_stop=diag_at_stop, log=log_path.read_text()[-3000:])


def test_the_node_stays_alive_and_answers_only_published_clouds(streamed):
    assert streamed["alive"], streamed["log"]
    answered = [key for _, key in streamed["answers"]]
    assert len(answered) >= 3, streamed["log"]
    good = set(streamed["published"])
    assert all(key in good for key in answered)                  # no malformed, no invented stamp
    assert not set(answered) & set(streamed["malformed"])
    assert len(answered) < len(streamed["published"])           # the stream outran the node


def test_after_the_stream_the_last_answer_is_about_one_of_the_last_clouds(streamed):
    published = streamed["published"]
    last = streamed["answers"][-1][1]
    # latest wins: at most one cloud waits while one is predicted, so the final answer is
    # about one of the last few published; a node with a backlog would be far behind
    assert last in published[-3:], (published.index(last), len(published))
    # and answers stopped: nothing about old clouds kept arriving long after the stream
    late = [key for t, key in streamed["answers"] if t > streamed["stopped"] + 0.5]
    assert all(published.index(key) >= len(published) - 3 for key in late)


def test_diagnostics_show_the_stream(streamed):
    during, diag = streamed["diag_at_stop"], streamed["diag"]
    assert float(during["answer_rate_hz"]) > 0 and float(during["input_rate_hz"]) > float(during["answer_rate_hz"])
    assert int(diag["dropped"]) > 0 and int(diag["rejected"]) > 0
    # the last answered cloud's age (stamp -> answer) is known and not seconds old
    age_ms = float(diag["input_age_ms_last"])
    assert 0 < age_ms < 1e3 * max(2.0, 4 * float(diag["inference_ms_median"]) / 1e3)
    assert float(diag["since_answer_s"]) >= 0
