"""``o2o bench-node``'s arithmetic (o2o_afford_ros/tools/bench_node.py), on hand-made streams: what
it reports must be what happened (the benchmark itself runs a node; it is not a test)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from o2o_afford_ros.commands.bench_node import phases_from_args
from o2o_afford_ros.tools import bench_node as benchmark


def _stream(rate_hz: float, seconds: float):
    return [((0, i), i / rate_hz) for i in range(int(rate_hz * seconds))]


def test_phase_stats_latency_behind_and_rate():
    published = _stream(10.0, 2.0)                    # 20 clouds, one every 0.1 s
    # the node answers clouds 0, 3, 6, ... each 0.25 s after its publish
    answers = [(published[i][1] + 0.25, published[i][0]) for i in range(0, 20, 3)]
    answers.append((5.0, (9, 9)))                     # a stamp never published is ignored
    stats = benchmark.phase_stats(published, answers, 2.0)
    assert stats["answers"] == 7 and stats["answers_per_s"] == pytest.approx(3.5)
    assert stats["latency_ms_median"] == pytest.approx(250.0)
    # 0.25 s after cloud i the newest published is i + 2 (cloud i + 3 leaves at +0.3 s),
    # except for the last answers, whose later clouds were never published
    assert stats["behind_median"] == 2 and stats["behind_max"] == 2
    assert stats["behind_periods_max"] == pytest.approx(2 * 3.5 / 10.0)


def test_phase_stats_of_a_backlog_shows_it():
    published = _stream(30.0, 2.0)
    # a node working through a queue: answer j is about cloud j, 0.12 s apart
    answers = [(0.1 + 0.12 * j, published[j][0]) for j in range(16)]
    stats = benchmark.phase_stats(published, answers, 2.0)
    assert stats["behind_max"] >= 40 and stats["latency_ms_max"] > 1300


def test_memory_growth_compares_the_last_quarter_with_the_second():
    # start-up growth before 25 % does not count; one allocator spike does not either
    samples = [(0.0, 50.0), (1.0, 100.0), (1.5, 100.0), (2.0, 100.0), (3.0, 102.0), (3.5, 102.0),
               (3.9, 130.0)]
    assert benchmark.memory_growth_pct(samples, 4.0) == pytest.approx(2.0)
    leak = [(t / 10, 100.0 + t) for t in range(41)]          # +1 MB every 0.1 s: caught
    assert benchmark.memory_growth_pct(leak, 4.0) > 15
    assert benchmark.memory_growth_pct([(0.0, 1.0)], 4.0) is None


def _row(points, rate, median, p95, per_s, behind, memory, malformed=0):
    return dict(points=points, rate_hz=rate, malformed_every=malformed, latency_ms_median=median,
                latency_ms_p95=p95, answers_per_s=per_s, behind_periods_max=behind,
                memory_growth_pct=memory, answers=10)


def test_judge_uses_the_same_sized_2hz_phase_as_reference():
    rows = [_row(10, 2.0, 100.0, 120.0, 2.0, 0.0, 0.0),
            _row(10, 30.0, 150.0, 199.0, 8.1, 1.9, 1.9),     # every goal just met
            _row(10, 30.0, 150.0, 201.0, 7.9, 2.1, 2.1, 7),  # every goal just missed
            _row(99, 2.0, 1000.0, 1100.0, 1.0, 0.0, 0.0),
            _row(99, 10.0, 1000.0, 1500.0, 0.9, 1.0, 0.5)]
    benchmark.judge(rows)
    assert rows[0]["goals"] is None and rows[3]["goals"] is None
    assert rows[1]["goals"] == dict(reference_rate_per_s=10.0, rate=True, p95_latency=True,
                                    behind=True, memory=True)
    assert not any(v for k, v in rows[2]["goals"].items() if k != "reference_rate_per_s")
    assert rows[4]["goals"]["reference_rate_per_s"] == pytest.approx(1.0) and rows[4]["goals"]["rate"]
    assert "MISSED" in benchmark.table(dict(phases=[
        dict(r, duration_s=1, node_scene_received=0, node_dropped=0, node_rejected=0,
             latency_ms_max=1.0, behind_median=0.0, behind_max=0) for r in rows]))


def test_enlarge_and_the_malformed_copy():
    xyz = np.random.default_rng(0).random((100, 3)).astype(np.float32)
    big = benchmark.enlarge(xyz, 1000)
    assert big.shape == (1000, 3) and np.abs(big[:100] - xyz).max() < 0.01
    pytest.importorskip("sensor_msgs.msg")
    from std_msgs.msg import Header

    from o2o_afford_ros.inputs import InputError, decode_scene
    from o2o_afford_ros.pointcloud2 import create_cloud_with_fields

    good = create_cloud_with_fields(Header(frame_id="f"), xyz, {})
    bad = benchmark.malformed_copy(good)
    assert len(bad.data) == len(good.data) - good.point_step
    decode_scene(good, np.eye(4), 10**6)
    with pytest.raises(InputError):
        decode_scene(bad, np.eye(4), 10**6)


def test_phases_from_flags():
    args = SimpleNamespace(rates="30,2,10", duration=5.0, malformed_every=7, large_points=1000)
    phases = phases_from_args(args, 100)
    assert [(p.points, p.rate_hz, p.duration_s, p.malformed_every) for p in phases] == [
        (100, 2.0, 5.0, 0), (100, 10.0, 5.0, 0), (100, 30.0, 5.0, 0), (100, 30.0, 10.0, 7),
        (1000, 2.0, 5.0, 0), (1000, 10.0, 5.0, 0)]
    with pytest.raises(ValueError, match="include 2"):
        phases_from_args(SimpleNamespace(**(args.__dict__ | dict(rates="10,30"))), 100)
    with pytest.raises(ValueError, match="exceed"):
        phases_from_args(SimpleNamespace(**(args.__dict__ | dict(large_points=50))), 100)
