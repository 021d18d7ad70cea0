"""What publishing a recorded cloud costs `o2o replay`: its raw CDR bytes vs a deserialized message.

    bash tools/hermetic.sh .venv/bin/python tools/bench_replay_publish.py [--points 1500,10000,100000] [--repeats 200]

For float32 x, y, z clouds of each size, one process publishes to a reliable subscriber in a
second node of the same process (over DDS, loopback) and times, per message, (a)
``Publisher.publish(cdr_bytes)`` (rclpy's raw path: what the replay does) and (b)
``rclpy.serialization.deserialize_message(cdr_bytes, PointCloud2)`` + ``publish(msg)`` (which
serializes it again).  rosbags' own deserialization gives dataclasses that rclpy cannot
publish (they would need a field-by-field copy into rclpy messages, more work than (b)), so it
is not a third way.  Prints one JSON line per size: median and 90th percentile microseconds.
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np


def _cpu() -> str:
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", default="1500,10000,100000")
    parser.add_argument("--repeats", type=int, default=200)
    args = parser.parse_args()

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import PointCloud2
    from std_msgs.msg import Header

    from o2o_afford_ros.pointcloud2 import create_cloud_xyz32

    ctx = rclpy.Context()
    rclpy.init(args=[], context=ctx)
    pub_node = rclpy.create_node("bench_replay_pub", context=ctx)
    sub_node = rclpy.create_node("bench_replay_sub", context=ctx)
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    got = []
    sub_node.create_subscription(PointCloud2, "bench_cloud", lambda m: got.append(1), qos)
    pub = pub_node.create_publisher(PointCloud2, "bench_cloud", qos)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(sub_node)
    end = time.monotonic() + 10
    while pub.get_subscription_count() == 0 and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    print(f"# {_cpu()}")
    rng = np.random.default_rng(0)
    for n in (int(v) for v in args.points.split(",")):
        raw = serialize_message(create_cloud_xyz32(Header(frame_id="base_link"),
                                                   rng.random((n, 3), dtype=np.float32)))
        times = {"raw": [], "deserialize+publish": []}
        for _ in range(args.repeats):
            for way in times:
                t0 = time.perf_counter()
                pub.publish(raw if way == "raw" else deserialize_message(raw, PointCloud2))
                times[way].append((time.perf_counter() - t0) * 1e6)
                executor.spin_once(timeout_sec=0.0)
        row = {"points": n, "bytes": len(raw)}
        for way, values in times.items():
            row[f"{way}_us_median"] = round(float(np.median(values)), 1)
            row[f"{way}_us_p90"] = round(float(np.percentile(values, 90)), 1)
        print(json.dumps(row))
    executor.shutdown()
    pub_node.destroy_node()
    sub_node.destroy_node()
    rclpy.shutdown(context=ctx)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
