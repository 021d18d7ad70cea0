"""Node benchmark (the goals in docs/node.md; a script, not a test):  ``python -m o2o_afford_ros.benchmark``.

Runs the node as its own process on a 10k-point shipped demo scan and measures, from this
(second) process:

1. **latency**: publish -> ``result`` received, one cloud at a time; the overhead is each
   message's end-to-end time minus the node's own ``inference_ms`` (goal: <= 30 ms).
2. **1 Hz**: one cloud per second (or per inference time when that is longer, said in the
   report); goal: every cloud gets a result (no loss).
3. **30 Hz flood** for ``--flood-s`` seconds: node RSS (``/proc/<pid>/status``) sampled each
   second, growth after the warm-up third (goal < 5 %); every result's latency against its
   input (goal <= 2 inference times), as a multiple of the quiet inference time of step 1
   and of that result's own inference time (the flood itself takes CPU from inference on a
   small machine); the node's received and drop counters (/diagnostics).

Prints a table and writes ``--out`` JSON.  Medians over repeats; the reference for the
ratios is the node's own inference time measured in the same run.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np


def _rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status") as handle:
        for line in handle:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def _latency(client, demo, frame: str, repeats: int, timeout: float) -> dict:
    e2e, inference, _ = client.timed_round_trips(demo.scene_xyz, frame, repeats, timeout,
                                                 normals=demo.scene_normals)
    overhead = e2e - inference
    return dict(repeats=repeats, e2e_ms_median=float(np.median(e2e)),
                inference_ms_median=float(np.median(inference)),
                overhead_ms_median=float(np.median(overhead)), overhead_ms_max=float(overhead.max()),
                goal_overhead_ms=30.0, meets_goal=bool(np.median(overhead) <= 30.0))


def _paced(client, demo, frame: str, rate_hz: float, duration_s: float, pid: int, settle_s: float):
    """Publish at ``rate_hz`` for ``duration_s`` -> (sent {stamp: t}, rss samples [(t, MB)])."""
    period = 1.0 / rate_hz
    sent, rss = {}, []
    start = time.perf_counter()
    next_pub, next_rss = start, start
    while time.perf_counter() - start < duration_s:
        now = time.perf_counter()
        if now >= next_pub:
            msg = client.cloud(demo.scene_xyz, frame, normals=demo.scene_normals)
            client.publish_scene(msg)
            sent[(msg.header.stamp.sec, msg.header.stamp.nanosec)] = time.perf_counter()
            next_pub += period
        if now >= next_rss:
            rss.append((now - start, _rss_mb(pid)))
            next_rss += 1.0
        client.executor.spin_once(timeout_sec=max(0.0, min(next_pub, next_rss) - time.perf_counter()))
    client.spin_until(lambda: False, settle_s)  # collect the last results
    return sent, rss


def _results_for(client, sent: dict) -> dict:
    """{stamp: (latency ms from its publish to its result, that result's inference_ms)}."""
    got = {}
    for t, msg in client.received["result"]:
        key = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        if key in sent:
            got[key] = ((t - sent[key]) * 1e3, float(msg.inference_ms))
    return got


def run(weights: str, task: str, repeats: int, steady_s: float, flood_s: float, flood_hz: float) -> dict:
    from o2o_afford_ros import demo_scenes
    from o2o_afford_ros.client import AffordanceClient
    from o2o_afford_ros.demo import start_node, stop_node
    from o2o_afford_ros.models import resolve_weights

    path = resolve_weights(task, weights)
    demo = demo_scenes.load_shipped(task)
    namespace = f"/o2o_bench_{os.getpid()}"
    log = Path("demo_out") / "bench_node.log"
    log.parent.mkdir(exist_ok=True)
    proc = start_node(namespace, {"task": task, "weights": str(path), "trigger": "topic"}, log)
    client = AffordanceClient(namespace, node_name="bench_publisher", keep=4096)
    report: dict = dict(task=task, weights=str(path), scene_points=int(len(demo.scene_xyz)))
    try:
        if not client.wait_for_node(90.0):
            raise RuntimeError(f"node did not start; see {log}")
        if not client.publish_object(demo.object_xyz, "bench", confirm_timeout=30.0):
            raise RuntimeError("the node did not report the object cloud")
        report["latency"] = lat = _latency(client, demo, "bench", repeats, 120.0)
        inference_s = lat["inference_ms_median"] / 1e3
        rate = min(1.0, 1.0 / (1.5 * inference_s))
        sent, _ = _paced(client, demo, "bench", rate, steady_s, proc.pid, settle_s=3 * inference_s + 1)
        got = _results_for(client, sent)
        report["steady"] = dict(rate_hz=rate, sent=len(sent), results=len(got), lost=len(sent) - len(got),
                                note="" if rate == 1.0 else "rate lowered below 1 Hz: inference is slower than 0.67 s")
        before = client.diagnostics_values()
        sent, rss = _paced(client, demo, "bench", flood_hz, flood_s, proc.pid, settle_s=3 * inference_s + 1)
        client.spin_until(lambda: False, 1.5)
        after = client.diagnostics_values()
        got = _results_for(client, sent)
        lat_ms = np.asarray([v[0] for v in got.values()])
        own = np.asarray([v[0] / v[1] for v in got.values() if v[1] > 0])
        warm = [mb for t, mb in rss if t >= flood_s / 3]
        report["flood"] = dict(
            rate_hz=flood_hz, duration_s=flood_s, sent=len(sent), results=len(got),
            dropped_counted=int(after.get("dropped", 0)) - int(before.get("dropped", 0)),
            result_latency_ms_max=float(lat_ms.max()) if len(lat_ms) else None,
            result_latency_ms_median=float(np.median(lat_ms)) if len(lat_ms) else None,
            max_latency_in_inference_times=(float(lat_ms.max()) / lat["inference_ms_median"]) if len(lat_ms) else None,
            max_latency_in_own_inference_times=float(own.max()) if len(own) else None,
            flood_inference_ms_median=float(np.median([v[1] for v in got.values()])) if got else None,
            node_scene_received=int(after.get("scene_received", 0)) - int(before.get("scene_received", 0)),
            rss_mb_after_warmup=warm[0] if warm else None, rss_mb_end=warm[-1] if warm else None,
            rss_growth_pct=(100.0 * (max(warm) - warm[0]) / warm[0]) if warm else None,
            rss_samples=[round(mb, 1) for _, mb in rss])
    finally:
        client.close()
        report["node_exit_code"] = stop_node(proc)
    return report


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m o2o_afford_ros.benchmark", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="placement")
    parser.add_argument("--weights", default="", help="checkpoint (default: the shipped weights)")
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--steady-s", type=float, default=15.0)
    parser.add_argument("--flood-s", type=float, default=60.0)
    parser.add_argument("--flood-hz", type=float, default=30.0)
    parser.add_argument("--out", default="demo_out/bench_node.json")
    args = parser.parse_args(argv)
    try:
        report = run(args.weights, args.task, args.repeats, args.steady_s, args.flood_s, args.flood_hz)
    except (ValueError, FileNotFoundError, RuntimeError) as exc:
        print(f"benchmark: error: {exc}", file=sys.stderr)
        return 2
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(report, indent=2) + "\n")
    lat, steady, flood = report["latency"], report["steady"], report["flood"]
    print(f"scene {report['scene_points']} points, task {report['task']}")
    print(f"latency   e2e {lat['e2e_ms_median']:.1f} ms = inference {lat['inference_ms_median']:.1f} ms "
          f"+ overhead {lat['overhead_ms_median']:.1f} ms (median of {lat['repeats']}; goal <= 30 ms)")
    print(f"steady    {steady['rate_hz']:.2f} Hz: {steady['results']}/{steady['sent']} results, "
          f"{steady['lost']} lost {steady['note']}")
    print(f"flood     {flood['rate_hz']:.0f} Hz x {flood['duration_s']:.0f} s: {flood['results']} results of "
          f"{flood['sent']} sent, {flood['node_scene_received']} received by the node, "
          f"{flood['dropped_counted']} drops counted; worst result {flood['max_latency_in_inference_times']:.2f} "
          f"x the quiet inference time ({flood['max_latency_in_own_inference_times']:.2f} x its own; "
          f"median inference under flood {flood['flood_inference_ms_median']:.0f} ms) after its input (goal <= 2); "
          f"RSS {flood['rss_mb_after_warmup']:.0f} -> {flood['rss_mb_end']:.0f} MB, growth "
          f"{flood['rss_growth_pct']:.1f} % (goal < 5 %)")
    print(f"node exit code {report['node_exit_code']}; wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
